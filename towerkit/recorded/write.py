"""A simulated dataset written as a recording (docs/DATASET.md "Recorded data"): what makes the recorded path
testable end to end against the simulator's own evaluation.

Each scenario of the chosen split becomes one approach: its detected boxes (boxes.csv, detected rows, the same
4-decimal values) become detections.csv rows stamped `start + frame / fps` in UTC, and its truth becomes ADS-B-like
surveillance: every k-th frame (k = round(fps / surveillance_hz), plus the last frame, so the approach's end is
covered), with the pressure altitude a transponder would report at the truth's MSL height under `qnh_hpa` (ISA,
towerkit.recorded.altitude) and/or the geometric altitude above the ellipsoid, in feet. Callsign = scenario id, so
the recorded report's approaches carry the dataset's scenario ids. A scenario starts at `start_date` at its time of
day (local, `utc_offset_hours`); a second scenario at the same time of day flies a day later.
"""

from __future__ import annotations

from datetime import date, datetime, timedelta, timezone
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import pandas as pd
import yaml
from pydantic import BaseModel, ConfigDict, Field

from towerkit.data import MIXED_FLEET, load_dataset
from towerkit.data.tables import csv_text
from towerkit.errors import DataError
from towerkit.files import write_text_atomic
from towerkit.geo import METRES_PER_FT
from towerkit.recorded.altitude import msl_to_pressure_altitude_ft
from towerkit.recorded.format import DETECTIONS_FILE, META_FILE, SURVEILLANCE_FILE, AltitudeKind, RecordingMeta
from towerkit.recorded.times import format_time_utc


class RecordingWriteConfig(BaseModel):
    """How a dataset is written as a recording."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    split: Literal["train", "test"] | None = "test"
    start_date: date = date(2026, 12, 16)
    #: The dataset's times of day are local; UTC = local - this.
    utc_offset_hours: Annotated[float, Field(ge=-14.0, le=14.0)] = 0.0
    qnh_hpa: Annotated[float, Field(ge=870.0, le=1085.0)] = 1021.0
    #: Write qnh_hpa into recording.yaml (False: a recording whose QNH was not noted).
    write_qnh: bool = True
    altitude: AltitudeKind = "barometric"
    surveillance_hz: Annotated[float, Field(gt=0.0, le=30.0)] = 1.0
    #: Quantise pressure altitude as ADS-B does (25 ft); None: 0.1 ft.
    baro_step_ft: Annotated[float, Field(gt=0.0, le=100.0)] | None = None
    max_truth_gap_s: Annotated[float, Field(gt=0.0, le=60.0)] = 2.0


def _starts(scenarios: pd.DataFrame, config: RecordingWriteConfig) -> dict[str, float]:
    """Scenario id -> UTC epoch seconds of its frame 0."""
    starts, used = {}, {}
    for sid, time_of_day in zip(scenarios["scenario_id"], scenarios["time_of_day"]):
        hours, minutes = (int(v) for v in str(time_of_day).split(":"))
        day = used.get(time_of_day, 0)
        used[time_of_day] = day + 1
        local = datetime.combine(config.start_date, datetime.min.time(), tzinfo=timezone.utc) + timedelta(
            days=day, hours=hours, minutes=minutes)
        starts[str(sid)] = (local - timedelta(hours=config.utc_offset_hours)).timestamp()
    return starts


def write_recording(dataset_dir: Path | str, out_dir: Path | str, config: RecordingWriteConfig = RecordingWriteConfig()
                    ) -> RecordingMeta:
    """Write the scenarios of `config.split` of a dataset directory as a recording directory; returns its meta."""
    dataset = load_dataset(dataset_dir)
    scenarios = dataset.scenarios
    if config.split is not None:
        scenarios = scenarios[scenarios["split"] == config.split]
    if scenarios.empty:
        raise DataError(f"{Path(dataset_dir) / 'scenarios.csv'}: no scenario with split {config.split!r}")
    starts = _starts(scenarios, config)
    fps = dataset.fps
    manifest = dataset.manifest
    keep = list(starts)
    boxes = dataset.boxes[dataset.boxes["scenario_id"].astype(str).isin(keep) & (dataset.boxes["detected"] == 1)]
    boxes = boxes.assign(_t=boxes["scenario_id"].astype(str).map(starts) + boxes["frame"] / fps)
    boxes = boxes.sort_values(["_t", "camera_id"], kind="stable")
    detections = {"time_utc": ([format_time_utc(t) for t in boxes["_t"]], "str"),
                  "camera_id": (boxes["camera_id"].astype(str).tolist(), "str"),
                  **{c: (boxes[c].to_numpy(np.float64), 4) for c in ("x_px", "y_px", "w_px", "h_px")}}
    truth = dataset.truth[dataset.truth["scenario_id"].astype(str).isin(keep)]
    step = max(1, int(round(fps / config.surveillance_hz)))
    parts = []
    for k, (sid, rows) in enumerate(truth.groupby(truth["scenario_id"].astype(str), sort=False)):
        rows = rows.sort_values("frame")
        frames = rows["frame"].to_numpy()
        take = (frames % step == 0) | (frames == frames.max())
        parts.append(rows[take].assign(_t=starts[sid] + rows["frame"][take] / fps, _icao24=f"{0x760000 + k:06x}"))
    survey = pd.concat(parts).sort_values("_t", kind="stable")
    baro = msl_to_pressure_altitude_ft(survey["h_msl_m"].to_numpy(np.float64), config.qnh_hpa)
    if config.baro_step_ft is not None:
        baro = np.round(baro / config.baro_step_ft) * config.baro_step_ft
    surveillance = {"time_utc": ([format_time_utc(t) for t in survey["_t"]], "str"),
                    "lat_deg": (survey["lat_deg"].to_numpy(np.float64), 9),
                    "lon_deg": (survey["lon_deg"].to_numpy(np.float64), 9)}
    if config.altitude in ("barometric", "both"):
        surveillance["alt_baro_ft"] = (baro, 1)
    if config.altitude in ("geometric", "both"):
        surveillance["alt_geom_ft"] = (survey["h_ell_m"].to_numpy(np.float64) / METRES_PER_FT, 1)
    surveillance.update({"aircraft_type": (survey["scenario_id"].astype(str).map(
                             {s: dataset.aircraft_of(s) for s in keep}).tolist(), "str"),
                         "callsign": (survey["scenario_id"].astype(str).tolist(), "str"),
                         "icao24": (survey["_icao24"].tolist(), "str")})
    meta = RecordingMeta(
        airport=str(manifest["airport"]), runway=str(manifest["runway"]), cameras=dataset.camera_ids,
        qnh_hpa=config.qnh_hpa if config.write_qnh else None, altitude=config.altitude,
        aircraft_type=None if str(manifest["aircraft_type"]) == MIXED_FLEET else str(manifest["aircraft_type"]), fps=fps, utc_offset_hours=config.utc_offset_hours,
        max_truth_gap_s=config.max_truth_gap_s,
        time_base=(f"written by towerkit.recorded.write_recording from the {config.split or 'whole'} split of "
                   f"{Path(dataset_dir).name}: camera times are start + frame / {fps:g} fps (cameras in sync), "
                   f"surveillance every {step} frame(s) ({fps / step:g} Hz) plus each approach's last frame"),
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / DETECTIONS_FILE, csv_text(detections))
    write_text_atomic(out / SURVEILLANCE_FILE, csv_text(surveillance))
    text = yaml.safe_dump(meta.model_dump(mode="json", exclude_none=True), sort_keys=False, allow_unicode=True)
    write_text_atomic(out / META_FILE, "# towerkit recording (docs/DATASET.md, Recorded data)\n" + text)
    return meta
