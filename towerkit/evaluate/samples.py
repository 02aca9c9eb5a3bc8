"""The frames an evaluation scores: truth, attitude, true and detected boxes as parallel read-only numpy arrays.

Built from a loaded dataset (towerkit.data: its frame-sets and their pivoted boxes) so that every method of one
report (the learned model, the baselines, the bound) is scored on exactly the same frames. Truth and true boxes are
labels: methods only ever see `boxes_px` where `detected` is set.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from towerkit.data import Dataset, load_dataset
from towerkit.errors import DataError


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
    cross, up), dtt_nm (true distance to touchdown), track_deg, pitch_deg, bank_deg, t_s (seconds since the
    scenario's start; None when the source has no times: methods that filter over time then cannot run) and
    heading_deg (the body yaw; None at construction means no wind: heading = track).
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
    heading_deg: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.heading_deg is None:
            object.__setattr__(self, "heading_deg", self.track_deg)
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


def eval_set_of(dataset: Dataset, split: str | None = "test") -> EvalSet:
    """The EvalSet of the scenarios of `split` (None: every scenario): every frame-set of those scenarios (missed
    detections included; `with_any_detection` gives the paper's sample set), slots = the dataset's cameras."""
    scenarios = dataset.scenarios
    if split is not None:
        scenarios = scenarios[scenarios["split"] == split]
        if scenarios.empty:
            raise DataError(
                f"{dataset.root / 'scenarios.csv'}: no scenario has split {split!r} (splits: {sorted(set(dataset.scenarios['split']))})"
            )
    time_of_day = dict(zip(scenarios["scenario_id"], scenarios["time_of_day"]))
    keys, slots = dataset.frame_keys, dataset.slots
    take = np.flatnonzero(keys["scenario_id"].isin(list(time_of_day)).to_numpy())
    rows = keys.iloc[take]
    return EvalSet(
        camera_ids=slots.camera_ids,
        scenario_id=rows["scenario_id"].to_numpy(str),
        frame=rows["frame"].to_numpy(np.int64),
        time_of_day=rows["scenario_id"].map(time_of_day).to_numpy(str),
        lat_deg=rows["lat_deg"].to_numpy(np.float64),
        lon_deg=rows["lon_deg"].to_numpy(np.float64),
        h_ell_m=rows["h_ell_m"].to_numpy(np.float64),
        runway_m=rows[["along_m", "cross_m", "up_m"]].to_numpy(np.float64),
        dtt_nm=rows["dtt_nm"].to_numpy(np.float64),
        track_deg=rows["track_deg"].to_numpy(np.float64),
        heading_deg=rows["heading_deg"].to_numpy(np.float64),
        pitch_deg=rows["pitch_deg"].to_numpy(np.float64),
        bank_deg=rows["bank_deg"].to_numpy(np.float64),
        true_boxes_px=slots.true_boxes_px[take],
        visible=slots.visible[take],
        boxes_px=slots.boxes_px[take],
        detected=slots.detected[take],
        t_s=rows["t_s"].to_numpy(np.float64),
    )


def load_eval_set(root: Path | str, split: str | None = "test") -> tuple[EvalSet, Dataset]:
    """Load a dataset directory (towerkit.data.load_dataset validates it) and its EvalSet of `split`."""
    dataset = load_dataset(root)
    return eval_set_of(dataset, split), dataset
