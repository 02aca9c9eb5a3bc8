"""The frames an evaluation scores: truth, attitude, true and detected boxes as parallel read-only numpy arrays.

Built from the dataset directory's tables (docs/ARCHITECTURE.md: scenarios.csv, truth.csv, boxes.csv) so that every
method of one report (the learned model, the baselines, the bound) is scored on exactly the same frames. Truth and
true boxes are labels: methods only ever see `boxes_px` where `detected` is set.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from towerkit.errors import DataError

if TYPE_CHECKING:
    from towerkit.sim.dataset import Dataset

BOX_FIELDS = ("x_px", "y_px", "w_px", "h_px")
TRUE_BOX_FIELDS = ("true_x_px", "true_y_px", "true_w_px", "true_h_px")
TRUTH_FIELDS = ("lat_deg", "lon_deg", "h_ell_m", "along_m", "cross_m", "up_m", "dtt_nm", "track_deg", "pitch_deg", "bank_deg")


def _read_only(array: np.ndarray) -> np.ndarray:
    """A read-only array: the caller's own array is copied, never frozen in place."""
    if array.flags.writeable:
        array = array.copy()
        array.setflags(write=False)
    return array


@dataclass(frozen=True)
class EvalSet:
    """S frames over N camera slots (`camera_ids`, sorted).

    Per frame (S,): scenario_id, frame, time_of_day ('HH:MM'), lat_deg, lon_deg, h_ell_m, runway_m (S, 3: along,
    cross, up), dtt_nm (true distance to touchdown), track_deg, pitch_deg, bank_deg, and t_s (seconds since the
    scenario's start; None when the source has no times: methods that filter over time then cannot run).
    Per frame and camera: true_boxes_px (S, N, 4) and visible (S, N); boxes_px (S, N, 4, NaN where missed) and
    detected (S, N). Arrays are read-only; the `with_*` methods return new sets.
    """

    camera_ids: tuple[str, ...]
    scenario_id: np.ndarray
    frame: np.ndarray
    time_of_day: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_ell_m: np.ndarray
    runway_m: np.ndarray
    dtt_nm: np.ndarray
    track_deg: np.ndarray
    pitch_deg: np.ndarray
    bank_deg: np.ndarray
    true_boxes_px: np.ndarray
    visible: np.ndarray
    boxes_px: np.ndarray
    detected: np.ndarray
    t_s: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.frame.shape[0]
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, np.ndarray):
                if value.shape[0] != n:
                    raise ValueError(f"EvalSet.{item.name} has {value.shape[0]} rows, frame has {n}")
                object.__setattr__(self, item.name, _read_only(value))
        slots = len(self.camera_ids)
        if self.boxes_px.shape[1:] != (slots, 4) or self.detected.shape[1:] != (slots,):
            raise ValueError(f"EvalSet boxes {self.boxes_px.shape} / detected {self.detected.shape} need {slots} slots")

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    @property
    def n_cameras(self) -> np.ndarray:
        """(S,) how many cameras detected the aircraft in each frame."""
        return self.detected.sum(axis=1)

    def take(self, index: np.ndarray) -> "EvalSet":
        """Frames by integer index or boolean mask."""
        arrays = {f.name: None if getattr(self, f.name) is None else getattr(self, f.name)[index]
                  for f in fields(self) if f.name != "camera_ids"}
        return EvalSet(camera_ids=self.camera_ids, **arrays)

    def with_any_detection(self) -> "EvalSet":
        """Only frames that at least one camera detected (the paper evaluates on those)."""
        return self.take(self.detected.any(axis=1))

    def with_detections(self, boxes_px: np.ndarray, detected: np.ndarray) -> "EvalSet":
        """The same frames with other detections (e.g. re-drawn under another noise model)."""
        boxes = np.where(np.asarray(detected, bool)[..., None], np.asarray(boxes_px, np.float64), np.nan)
        return replace(self, boxes_px=boxes, detected=np.asarray(detected, bool))

    def without_cameras(self, camera_ids: Sequence[str]) -> "EvalSet":
        """The same frames with the listed cameras' detections removed (a camera out of service at test time)."""
        unknown = sorted(set(camera_ids) - set(self.camera_ids))
        if unknown:
            raise DataError(f"cannot drop cameras {unknown}: this data has cameras {list(self.camera_ids)}")
        keep = np.array([c not in camera_ids for c in self.camera_ids])
        return self.with_detections(self.boxes_px, self.detected & keep[None, :])


def _scenario_column(table: pd.DataFrame) -> pd.Series:
    return table["scenario_id"].astype(str)


def eval_set_from_tables(
    scenarios: pd.DataFrame,
    truth: pd.DataFrame,
    boxes: pd.DataFrame,
    camera_ids: Sequence[str],
    split: str | None = "test",
) -> EvalSet:
    """Pivot the dataset tables into an EvalSet of the scenarios of `split` (None: every scenario).

    Every frame of truth.csv in those scenarios becomes one EvalSet row (missed detections included; use
    `with_any_detection` for the paper's sample set).
    """
    missing = [c for c in ("scenario_id", "frame", *TRUTH_FIELDS) if c not in truth.columns]
    if missing:
        raise DataError(f"truth.csv: missing columns {missing}")
    missing = [c for c in ("scenario_id", "frame", "camera_id", "visible", "detected", *BOX_FIELDS, *TRUE_BOX_FIELDS) if c not in boxes.columns]
    if missing:
        raise DataError(f"boxes.csv: missing columns {missing}")
    scen = scenarios.assign(scenario_id=_scenario_column(scenarios))
    if split is not None:
        scen = scen[scen["split"].astype(str) == split]
        if scen.empty:
            raise DataError(f"scenarios.csv: no scenario has split {split!r} (splits: {sorted(set(scenarios['split']))})")
    time_of_day = dict(zip(scen["scenario_id"], scen["time_of_day"].astype(str) if "time_of_day" in scen else ["?"] * len(scen)))
    rows = truth.assign(scenario_id=_scenario_column(truth))
    rows = rows[rows["scenario_id"].isin(list(time_of_day))].sort_values(["scenario_id", "frame"], kind="stable")
    rows = rows.reset_index(drop=True)
    if rows.duplicated(["scenario_id", "frame"]).any():
        raise DataError("truth.csv: (scenario_id, frame) pairs must be unique")
    ids = tuple(sorted(camera_ids))
    n = len(rows)
    index = pd.MultiIndex.from_frame(rows[["scenario_id", "frame"]])
    true_boxes = np.full((n, len(ids), 4), np.nan)
    observed = np.full((n, len(ids), 4), np.nan)
    visible = np.zeros((n, len(ids)), dtype=bool)
    detected = np.zeros((n, len(ids)), dtype=bool)
    table = boxes.assign(scenario_id=_scenario_column(boxes), camera_id=boxes["camera_id"].astype(str))
    for j, camera_id in enumerate(ids):
        mine = table[table["camera_id"] == camera_id]
        position = index.get_indexer(pd.MultiIndex.from_frame(mine[["scenario_id", "frame"]]))
        mine, position = mine[position >= 0], position[position >= 0]
        true_boxes[position, j] = mine[list(TRUE_BOX_FIELDS)].to_numpy(np.float64)
        visible[position, j] = mine["visible"].to_numpy() == 1
        found = mine["detected"].to_numpy() == 1
        observed[position[found], j] = mine.loc[found, list(BOX_FIELDS)].to_numpy(np.float64)
        detected[position[found], j] = True
    if not np.isfinite(observed[detected]).all():
        raise DataError("boxes.csv: rows with detected = 1 need finite x_px, y_px, w_px, h_px")
    return EvalSet(
        camera_ids=ids,
        scenario_id=rows["scenario_id"].to_numpy(str),
        frame=rows["frame"].to_numpy(np.int64),
        time_of_day=rows["scenario_id"].map(time_of_day).to_numpy(str),
        lat_deg=rows["lat_deg"].to_numpy(np.float64),
        lon_deg=rows["lon_deg"].to_numpy(np.float64),
        h_ell_m=rows["h_ell_m"].to_numpy(np.float64),
        runway_m=rows[["along_m", "cross_m", "up_m"]].to_numpy(np.float64),
        dtt_nm=rows["dtt_nm"].to_numpy(np.float64),
        track_deg=rows["track_deg"].to_numpy(np.float64),
        pitch_deg=rows["pitch_deg"].to_numpy(np.float64),
        bank_deg=rows["bank_deg"].to_numpy(np.float64),
        true_boxes_px=true_boxes,
        visible=visible,
        boxes_px=observed,
        detected=detected,
        t_s=rows["t_s"].to_numpy(np.float64) if "t_s" in rows.columns else None,
    )


def load_eval_set(root: Path | str, split: str | None = "test") -> tuple[EvalSet, "Dataset"]:
    """Read a dataset directory (validated by `towerkit.sim.dataset.load_dataset`) into the EvalSet of `split`
    (every frame; `with_any_detection` gives the paper's sample set) and the loaded Dataset."""
    from towerkit.sim.dataset import load_dataset

    dataset = load_dataset(Path(root))
    samples = eval_set_from_tables(dataset.scenarios, dataset.truth, dataset.boxes, dataset.camera_ids, split)
    return samples, dataset
