"""Frame-sets: one row per (scenario, frame), one slot per camera (sorted ids), and the one pivot that turns the
long boxes table (one row per frame and camera: boxes.csv, an observations CSV) into them.

Boxes are inputs only where the detector reported them (`detected`); the true boxes are labels and never inputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from towerkit.errors import DataError

BOX_FIELDS = ("x_px", "y_px", "w_px", "h_px")
TRUE_BOX_FIELDS = ("true_x_px", "true_y_px", "true_w_px", "true_h_px")
KEY_FIELDS = ("scenario_id", "frame")


@dataclass(frozen=True)
class SlotBoxes:
    """The pivot of a boxes table onto S frame-sets x N camera slots (`camera_ids`), float64 as read.

    boxes_px (S, N, 4), NaN where the camera did not detect; detected (S, N). true_boxes_px (S, N, 4) and visible
    (S, N) where the table has the true-box columns (boxes.csv does), else None.
    """

    camera_ids: tuple[str, ...]
    boxes_px: np.ndarray
    detected: np.ndarray
    true_boxes_px: np.ndarray | None = None
    visible: np.ndarray | None = None


def pivot_boxes(boxes: pd.DataFrame, keys: pd.DataFrame, camera_ids: Sequence[str], source: str = "boxes.csv") -> SlotBoxes:
    """Long boxes table -> SlotBoxes aligned with the rows of `keys` (scenario_id, frame) and the slots `camera_ids`.

    Rows of other cameras are ignored. A row whose (scenario_id, frame) is not in `keys`, or a second row for the
    same frame-set and camera, is a DataError naming `source`. The box values are not re-checked: the table's reader
    did that (towerkit.data.schema, towerkit.train.observations).
    """
    ids = tuple(camera_ids)
    n, c = len(keys), len(ids)
    slot = pd.Index(ids).get_indexer(boxes["camera_id"].astype(str))
    mine = slot >= 0
    table, slot = boxes[mine], slot[mine]
    row = pd.MultiIndex.from_frame(keys[list(KEY_FIELDS)]).get_indexer(pd.MultiIndex.from_frame(table[list(KEY_FIELDS)]))
    if (row < 0).any():
        bad = table.iloc[int(np.flatnonzero(row < 0)[0])]
        raise DataError(f"{source}: row for scenario {bad['scenario_id']} frame {bad['frame']} has no truth row")
    cell = row * max(c, 1) + slot
    repeated = pd.Series(cell).duplicated().to_numpy()
    if repeated.any():
        bad = table.iloc[int(np.flatnonzero(repeated)[0])]
        raise DataError(
            f"{source}: scenario {bad['scenario_id']} frame {bad['frame']} camera {bad['camera_id']} has more than one row"
        )
    found = table["detected"].to_numpy() == 1
    boxes_px = np.full((n, c, 4), np.nan)
    detected = np.zeros((n, c), dtype=bool)
    boxes_px[row[found], slot[found]] = table.loc[found, list(BOX_FIELDS)].to_numpy(np.float64)
    detected[row[found], slot[found]] = True
    if not all(name in table.columns for name in (*TRUE_BOX_FIELDS, "visible")):
        return SlotBoxes(ids, boxes_px, detected)
    true_boxes_px = np.full((n, c, 4), np.nan)
    visible = np.zeros((n, c), dtype=bool)
    true_boxes_px[row, slot] = table[list(TRUE_BOX_FIELDS)].to_numpy(np.float64)
    visible[row, slot] = table["visible"].to_numpy() == 1
    return SlotBoxes(ids, boxes_px, detected, true_boxes_px, visible)


@dataclass(frozen=True)
class FrameSets:
    """What training sees: parallel arrays over S frame-sets and N camera slots (`camera_ids`, sorted). Read-only
    by convention.

    boxes_px (S, N, 4) float32, NaN where the camera did not detect; detected (S, N) bool;
    runway_m (S, 3) float64 (along, cross, up); geodetic (S, 3) float64 (lat_deg, lon_deg, h_ell_m);
    dtt_nm (S,); scenario_id (S,) str; frame (S,) int64.
    """

    camera_ids: tuple[str, ...]
    scenario_id: np.ndarray
    frame: np.ndarray
    boxes_px: np.ndarray
    detected: np.ndarray
    runway_m: np.ndarray
    geodetic: np.ndarray
    dtt_nm: np.ndarray

    @classmethod
    def from_pivot(cls, keys: pd.DataFrame, slots: SlotBoxes, runway_m: np.ndarray, geodetic: np.ndarray,
                   dtt_nm: np.ndarray) -> "FrameSets":
        """Frame-sets from the pivot and the per-row truth (rows of `keys`)."""
        return cls(
            camera_ids=slots.camera_ids,
            scenario_id=keys["scenario_id"].to_numpy(dtype=str),
            frame=keys["frame"].to_numpy(dtype=np.int64),
            boxes_px=slots.boxes_px.astype(np.float32),
            detected=slots.detected,
            runway_m=np.asarray(runway_m, dtype=np.float64),
            geodetic=np.asarray(geodetic, dtype=np.float64),
            dtt_nm=np.asarray(dtt_nm, dtype=np.float64),
        )

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def take(self, index: np.ndarray) -> "FrameSets":
        """Rows by integer index or boolean mask (copies)."""
        return FrameSets(
            self.camera_ids, self.scenario_id[index], self.frame[index], self.boxes_px[index], self.detected[index],
            self.runway_m[index], self.geodetic[index], self.dtt_nm[index],
        )

    def of_scenarios(self, scenario_ids: Sequence[str]) -> "FrameSets":
        return self.take(np.isin(self.scenario_id, np.asarray(list(scenario_ids), dtype=str)))

    def with_any_detection(self) -> "FrameSets":
        """Only frame-sets that at least one camera detected (the paper trains and evaluates on those)."""
        return self.take(self.detected.any(axis=1))

    def select_cameras(self, camera_ids: Sequence[str]) -> "FrameSets":
        """Re-slot onto `camera_ids` (sorted); ids this data lacks become all-missing slots."""
        ids = tuple(sorted(camera_ids))
        boxes = np.full((len(self), len(ids), 4), np.nan, dtype=np.float32)
        detected = np.zeros((len(self), len(ids)), dtype=bool)
        for j, camera_id in enumerate(ids):
            if camera_id in self.camera_ids:
                i = self.camera_ids.index(camera_id)
                boxes[:, j] = self.boxes_px[:, i]
                detected[:, j] = self.detected[:, i]
        return FrameSets(ids, self.scenario_id, self.frame, boxes, detected, self.runway_m, self.geodetic, self.dtt_nm)
