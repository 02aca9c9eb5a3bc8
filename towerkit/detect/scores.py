"""Detection quality against truth (`towerkit detect-eval`): recall, precision, centre error, false alarms.

Matching, per camera and frame: each visible true box is paired with at most one detection, greedily by centre
distance (closest pair first, ties by truth row then detection row), and only within a gate of
max(`min_gate_px`, half the true box's longer side): a detection whose centre falls on the aircraft. Unpaired
detections are false detections. Rows are grouped by distance to touchdown into the benchmark bins
(0, 2], (2, 4], ..., (8, 10] NM (docs/CONVENTIONS.md section 3); a frame belongs to the bin of its nearest true aircraft.
Only frames that the truth file lists are scored; detections of other frames are counted as `ignored`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from towerkit.errors import DataError
from towerkit.geo.bins import BIN_EDGES_NM, bin_labels, distance_bin_index

__all__ = ["BIN_EDGES_NM", "DetectionScores", "gate_px", "match_frame", "score_detections", "score_files"]


@dataclass(frozen=True)
class DetectionScores:
    """The per-bin table (one row per bin and an "all" row) and the count of detections outside truth frames."""

    table: pd.DataFrame
    ignored_detections: int


def gate_px(true_xywh: np.ndarray, min_gate_px: float) -> np.ndarray:
    """(N,) the match gate of each true box: max(`min_gate_px`, half its longer side) (module docstring)."""
    return np.maximum(min_gate_px, np.asarray(true_xywh, np.float64)[..., 2:].max(axis=-1) / 2)


def match_frame(true_xywh: np.ndarray, det_xywh: np.ndarray, min_gate_px: float) -> list[tuple[int, int]]:
    """Greedy closest-first (truth index, detection index) pairs within each truth's gate."""
    if len(true_xywh) == 0 or len(det_xywh) == 0:
        return []
    dist = np.linalg.norm(true_xywh[:, None, :2] - det_xywh[None, :, :2], axis=2)
    gate = gate_px(true_xywh, min_gate_px)
    ti, di = np.nonzero(dist <= gate[:, None])
    order = np.lexsort((di, ti, dist[ti, di]))
    used_t, used_d, pairs = set(), set(), []
    for k in order:
        t, d = int(ti[k]), int(di[k])
        if t not in used_t and d not in used_d:
            used_t.add(t)
            used_d.add(d)
            pairs.append((t, d))
    return pairs


def _bin_label(dtt_nm: float) -> str | None:
    index = int(distance_bin_index(np.array([dtt_nm]))[0])
    return bin_labels()[index] if index >= 0 else None


def score_detections(detections: pd.DataFrame, truth: pd.DataFrame, min_gate_px: float = 3.0) -> DetectionScores:
    """Score a detections table (towerkit.detect.io schema) against a truth table; see the module docstring."""
    if truth.empty:
        raise DataError("truth holds no rows; nothing to score")
    visible = truth[truth["visible"]]
    bad = visible[["true_x_px", "true_y_px", "true_w_px", "true_h_px"]].isna().any(axis=1)
    if bad.any():
        row = visible[bad].iloc[0]
        raise DataError(f"truth row for frame {int(row['frame'])} camera {row['camera_id']} is visible but has "
                        "no box; fill true_x_px..true_h_px or set visible=0")
    truth_frames = truth.groupby(["camera_id", "frame"])["dtt_nm"].min()
    det_groups = {key: g for key, g in detections.groupby(["camera_id", "frame"])}
    vis_groups = {key: g for key, g in visible.groupby(["camera_id", "frame"])}
    ignored = sum(len(g) for key, g in det_groups.items() if key not in truth_frames.index)
    records = []  # one per frame: bin, visible count, found count, false count, centre errors, size errors
    cols = ["true_x_px", "true_y_px", "true_w_px", "true_h_px"]
    for key, dtt in truth_frames.items():
        t = vis_groups.get(key)
        d = det_groups.get(key)
        t_xywh = t[cols].to_numpy(np.float64) if t is not None else np.zeros((0, 4))
        d_xywh = d[["x_px", "y_px", "w_px", "h_px"]].to_numpy(np.float64) if d is not None else np.zeros((0, 4))
        pairs = match_frame(t_xywh, d_xywh, min_gate_px)
        errors = [float(np.linalg.norm(d_xywh[j, :2] - t_xywh[i, :2])) for i, j in pairs]
        size = [d_xywh[j, 2:] - t_xywh[i, 2:] for i, j in pairs]
        records.append((_bin_label(float(dtt)), len(t_xywh), len(pairs), len(d_xywh) - len(pairs), errors, size))
    rows = [_summary(label, [r for r in records if r[0] == label]) for label in bin_labels()]
    rows.append(_summary("all", records))
    return DetectionScores(pd.DataFrame(rows), ignored)


def _summary(label: str, records: list) -> dict:
    frames = len(records)
    visible = sum(r[1] for r in records)
    found = sum(r[2] for r in records)
    false = sum(r[3] for r in records)
    errors = np.array([e for r in records for e in r[4]])
    size = np.array([s for r in records for s in r[5]]).reshape(-1, 2)
    return {
        "bin_nm": label,
        "frames": frames,
        "visible": visible,
        "found": found,
        "recall": found / visible if visible else np.nan,
        "precision": found / (found + false) if found + false else np.nan,
        "centre_err_median_px": float(np.median(errors)) if errors.size else np.nan,
        "centre_err_p95_px": float(np.percentile(errors, 95)) if errors.size else np.nan,
        "w_err_median_px": float(np.median(size[:, 0])) if size.size else np.nan,
        "h_err_median_px": float(np.median(size[:, 1])) if size.size else np.nan,
        "false_detections": false,
        "false_per_100_frames": 100.0 * false / frames if frames else np.nan,
    }


def score_files(detections_csv: Path, truth_csv: Path, camera_id: str | None = None,
                scenario_id: str | None = None, min_gate_px: float = 3.0) -> DetectionScores:
    """Read a detections CSV and a truth CSV (towerkit.detect.io schemas) and score them; `camera_id` narrows
    both to one camera, `scenario_id` picks one scenario of a multi-scenario truth file."""
    from towerkit.detect.io import read_detections_csv, read_truth_csv

    detections = read_detections_csv(detections_csv)
    truth = read_truth_csv(truth_csv, camera_id, scenario_id)
    if camera_id is not None:
        detections = detections[detections["camera_id"] == camera_id]
    elif not set(detections["camera_id"]).issubset(set(truth["camera_id"])) and not detections.empty:
        extra = sorted(set(detections["camera_id"]) - set(truth["camera_id"]))
        raise DataError(f"{detections_csv}: camera(s) {', '.join(extra)} have no truth in {truth_csv}; "
                        "pass the matching truth file or --camera")
    return score_detections(detections, truth, min_gate_px)
