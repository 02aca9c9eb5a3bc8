"""The recording directory (docs/DATASET.md "Recorded data"): what a real session at a tower leaves on disk, read
and validated once.

    REC/recording.yaml     RecordingMeta: airport, runway, cameras, QNH, which altitude, time base, tolerances
    REC/detections.csv     time_utc, camera_id, x_px, y_px, w_px, h_px[, score]: one row per camera detection
    REC/surveillance.csv   time_utc, lat_deg, lon_deg, alt_baro_ft and/or alt_geom_ft[, aircraft_type, callsign,
                           icao24]: the ADS-B / multilateration truth of the observed aircraft

Why a format of its own and not the simulator's dataset: a recording has no frame index shared by the cameras
(each camera's clock stamps its boxes), and its truth comes at its own rate (ADS-B at 1-2 Hz) in its own units
(pressure altitude). Boxes follow towerkit's one convention (centre and size, full-frame pixels: docs/CONVENTIONS.md
section 5). Every bad value is one DataError naming the file, the line, the column and the rule (the CLI's exit 2).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from towerkit.descriptors import load_model
from towerkit.detect.io import read_csv_columns, require_numbers
from towerkit.errors import DataError, preview
from towerkit.recorded.times import parse_times_utc

META_FILE, DETECTIONS_FILE, SURVEILLANCE_FILE = "recording.yaml", "detections.csv", "surveillance.csv"
DETECTION_REQUIRED = ("time_utc", "camera_id", "x_px", "y_px", "w_px", "h_px")
DETECTION_OPTIONAL = ("score",)
SURVEILLANCE_REQUIRED = ("time_utc", "lat_deg", "lon_deg")
SURVEILLANCE_ALTITUDES = ("alt_baro_ft", "alt_geom_ft")
SURVEILLANCE_OPTIONAL = ("aircraft_type", "callsign", "icao24")
#: Altitudes outside this band (ft) are a unit mix-up (metres, flight levels), not an approach.
ALTITUDE_RANGE_FT = (-2000.0, 60000.0)
AltitudeKind = Literal["barometric", "geometric", "both"]


class RecordingMeta(BaseModel):
    """recording.yaml: what the CSVs are about and how to read them (docs/DATASET.md "Recorded data")."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: Literal[1] = 1
    airport: str
    runway: str
    cameras: Annotated[tuple[str, ...], Field(min_length=1)]
    #: The QNH (hPa) of the session; needed to turn pressure altitude into altitude above MSL.
    qnh_hpa: Annotated[float, Field(ge=870.0, le=1085.0)] | None = None
    #: Which altitude columns surveillance.csv has: both = geometric where given, barometric elsewhere.
    altitude: AltitudeKind
    #: What alt_geom_ft is measured from: the WGS84 ellipsoid (ADS-B version 2 GNSS height) or MSL.
    geometric_reference: Literal["ellipsoid", "msl"] = "ellipsoid"
    #: Aircraft type code for approaches whose surveillance rows name none (the geometric baselines need a size).
    aircraft_type: Annotated[str, Field(min_length=2, max_length=8)] | None = None
    #: Free text: the clocks (camera NTP/PTP, receiver GPS time), known offsets, how they were checked.
    time_base: str = ""
    #: Rows of different cameras closer in time than this are one frame-set (keep below half a frame interval).
    frame_tolerance_s: Annotated[float, Field(gt=0.0, le=0.5)] = 0.010
    #: Truth is interpolated only between surveillance samples at most this far apart; never extrapolated.
    max_truth_gap_s: Annotated[float, Field(gt=0.0, le=60.0)] = 2.0
    #: A longer silence, or a change of callsign/icao24, starts a new approach.
    approach_gap_s: Annotated[float, Field(gt=0.0, le=86400.0)] = 60.0
    #: Local time = UTC + this; only for the report's time-of-day groups.
    utc_offset_hours: Annotated[float, Field(ge=-14.0, le=14.0)] = 0.0
    #: The cameras' frame rate, when known: the report's `frame` column is then the frame index since the approach's
    #: first surveillance sample (else the frame-set's number within its approach).
    fps: Annotated[float, Field(gt=0.0, le=240.0)] | None = None

    @field_validator("airport")
    @classmethod
    def _icao(cls, value: str) -> str:
        if not re.fullmatch(r"[A-Z]{4}", value):
            raise ValueError("ICAO code must be four capital letters, e.g. 'WSSS'")
        return value

    @field_validator("cameras")
    @classmethod
    def _unique(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(value)) != len(value) or any(not c.strip() for c in value):
            raise ValueError("camera ids must be non-empty and listed once each")
        return value

    @model_validator(mode="after")
    def _gaps(self) -> "RecordingMeta":
        if self.approach_gap_s <= self.max_truth_gap_s:
            raise ValueError(f"approach_gap_s ({self.approach_gap_s:g}) must exceed max_truth_gap_s "
                             f"({self.max_truth_gap_s:g})")
        return self

    @property
    def altitude_columns(self) -> tuple[str, ...]:
        return {"barometric": ("alt_baro_ft",), "geometric": ("alt_geom_ft",), "both": SURVEILLANCE_ALTITUDES}[self.altitude]


@dataclass(frozen=True, eq=False)
class Recording:
    """A validated recording directory. `detections`: line, t_utc_s, camera_id, x_px, y_px, w_px, h_px, score (NaN
    when absent), in file order. `surveillance`: line, t_utc_s, lat_deg, lon_deg, alt_baro_ft, alt_geom_ft (NaN where
    absent), aircraft_type, callsign, icao24 (empty text where absent), times strictly increasing."""

    root: Path
    meta: RecordingMeta
    detections: pd.DataFrame = field(repr=False)
    surveillance: pd.DataFrame = field(repr=False)

    @property
    def camera_ids(self) -> tuple[str, ...]:
        """The recording's cameras, sorted: the camera slots of every array made from it."""
        return tuple(sorted(self.meta.cameras))


def _columns(path: Path, required: tuple[str, ...], optional: tuple[str, ...], what: str,
             text: tuple[str, ...] = ("time_utc",)) -> pd.DataFrame:
    if not path.is_file():
        raise DataError(f"{path}: missing; a recording directory holds {META_FILE}, {DETECTIONS_FILE} and "
                        f"{SURVEILLANCE_FILE} (docs/DATASET.md, Recorded data)")
    table = read_csv_columns(path, required, what, text)
    unknown = [c for c in table.columns if c not in required + optional]
    if unknown:
        raise DataError(f"{path}: unknown column {preview(str(unknown[0]))}; allowed: {', '.join(required + optional)}")
    return table


def _first_bad(path: Path, rows: np.ndarray, message: str) -> None:
    if rows.any():
        raise DataError(f"{path}: row {int(np.flatnonzero(rows)[0]) + 2}: {message}")


def read_detections(path: Path, meta: RecordingMeta) -> pd.DataFrame:
    """detections.csv, checked row by row (see the module docstring)."""
    table = _columns(path, DETECTION_REQUIRED, DETECTION_OPTIONAL, "recorded detections")
    times = parse_times_utc(table["time_utc"], path)
    require_numbers(table, path, ("x_px", "y_px", "w_px", "h_px"), finite=True)
    if "score" in table.columns:
        require_numbers(table, path, ("score",), allow_nan=True, finite=True)
        _first_bad(path, ((table["score"] < 0) | (table["score"] > 1)).to_numpy(), "score must be in [0, 1]")
    camera = table["camera_id"].astype("string").str.strip().fillna("")
    _first_bad(path, (camera == "").to_numpy(), "camera_id is empty")
    known = camera.isin(list(meta.cameras)).to_numpy()
    if not known.all():
        row = int(np.flatnonzero(~known)[0])
        raise DataError(f"{path}: row {row + 2}: camera_id {preview(str(camera.iloc[row]))} is not one of "
                        f"recording.yaml's cameras ({', '.join(meta.cameras)})")
    _first_bad(path, ((table["w_px"] <= 0) | (table["h_px"] <= 0)).to_numpy(), "w_px and h_px must be > 0")
    return pd.DataFrame({
        "line": np.arange(len(table), dtype=np.int64) + 2, "t_utc_s": times, "camera_id": camera.to_numpy(str),
        **{c: table[c].to_numpy(np.float64) for c in ("x_px", "y_px", "w_px", "h_px")},
        "score": table["score"].to_numpy(np.float64) if "score" in table.columns else np.full(len(table), np.nan),
    })


def _text(table: pd.DataFrame, column: str) -> np.ndarray:
    if column not in table.columns:
        return np.full(len(table), "", dtype=object)
    return table[column].astype("string").str.strip().fillna("").to_numpy(object)


def read_surveillance(path: Path, meta: RecordingMeta) -> pd.DataFrame:
    """surveillance.csv, checked row by row: positions in range, the altitude columns recording.yaml names, times
    strictly increasing (one aircraft at a time: filter a receiver's log by icao24 first)."""
    needed = meta.altitude_columns
    table = _columns(path, SURVEILLANCE_REQUIRED + needed, SURVEILLANCE_ALTITUDES + SURVEILLANCE_OPTIONAL,
                     "surveillance", ("time_utc", *SURVEILLANCE_OPTIONAL))
    times = parse_times_utc(table["time_utc"], path)
    require_numbers(table, path, ("lat_deg", "lon_deg"), finite=True)
    _first_bad(path, (table["lat_deg"].abs() > 90).to_numpy(), "lat_deg must be in [-90, 90]")
    _first_bad(path, (table["lon_deg"].abs() > 180).to_numpy(), "lon_deg must be in [-180, 180]")
    require_numbers(table, path, needed, allow_nan=meta.altitude == "both", finite=True)
    altitudes = {c: table[c].to_numpy(np.float64) if c in needed else np.full(len(table), np.nan)
                 for c in SURVEILLANCE_ALTITUDES}
    for column, values in altitudes.items():
        low, high = ALTITUDE_RANGE_FT
        _first_bad(path, (values < low) | (values > high),
                   f"{column} must be in [{low:g}, {high:g}] ft (feet, not metres or flight levels)")
    if meta.altitude == "both":
        _first_bad(path, np.isnan(altitudes["alt_baro_ft"]) & np.isnan(altitudes["alt_geom_ft"]),
                   "alt_baro_ft and alt_geom_ft are both empty; a row needs one of them")
    steps = np.diff(times) <= 0
    if steps.any():
        row = int(np.flatnonzero(steps)[0]) + 1
        raise DataError(f"{path}: row {row + 2}: time_utc is not after the previous row's; surveillance rows must "
                        "be in strictly increasing time, one aircraft at a time")
    return pd.DataFrame({
        "line": np.arange(len(table), dtype=np.int64) + 2, "t_utc_s": times,
        "lat_deg": table["lat_deg"].to_numpy(np.float64), "lon_deg": table["lon_deg"].to_numpy(np.float64),
        **altitudes, **{c: _text(table, c) for c in SURVEILLANCE_OPTIONAL},
    })


def load_recording(root: Path | str) -> Recording:
    """Read and validate a recording directory (recording.yaml errors are file:line:col, CSV errors file: row)."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: not a directory; a recording directory holds {META_FILE}, {DETECTIONS_FILE} and "
                        f"{SURVEILLANCE_FILE}")
    meta_path = root / META_FILE
    if not meta_path.is_file():
        raise DataError(f"{meta_path}: missing; a recording directory starts with its {META_FILE}")
    meta = load_model(meta_path, RecordingMeta)
    detections = read_detections(root / DETECTIONS_FILE, meta)
    surveillance = read_surveillance(root / SURVEILLANCE_FILE, meta)
    if len(surveillance) < 2:
        raise DataError(f"{root / SURVEILLANCE_FILE}: {len(surveillance)} row(s); interpolating the truth needs at "
                        "least two")
    return Recording(root, meta, detections, surveillance)
