"""Deterministic greedy non-maximum suppression (pure numpy).

Tiling produces the same aircraft several times (a coarse tile, a second-pass tile, two tiles at a seam); this
keeps one. The visiting order is a total order on box values, highest score first, ties broken by class id, then
x, y, w, h ascending, so the result does not depend on the order of the input rows (two rows equal in every value
are interchangeable). A box is dropped when its IoU with a kept box is strictly greater than the threshold, so the
kept boxes pairwise have IoU <= threshold and running NMS again changes nothing (idempotent).
"""

from __future__ import annotations

import numpy as np

from towerkit.detect.detections import Detections
from towerkit.errors import DetectorError

__all__ = ["iou_matrix", "nms", "stable_order"]


def stable_order(dets: Detections) -> np.ndarray:
    """Indices sorting `dets` by (-score, class_id, x, y, w, h): the order NMS visits boxes in."""
    x, y, w, h = dets.xywh.T
    return np.lexsort((h, w, y, x, dets.class_id, -dets.score.astype(np.float64)))


def iou_matrix(a_xyxy: np.ndarray, b_xyxy: np.ndarray) -> np.ndarray:
    """IoU of every box in `a` (N, 4) with every box in `b` (M, 4), corner format; shape (N, M)."""
    lo = np.maximum(a_xyxy[:, None, :2], b_xyxy[None, :, :2])
    hi = np.minimum(a_xyxy[:, None, 2:], b_xyxy[None, :, 2:])
    inter = np.prod(np.clip(hi - lo, 0.0, None), axis=2)
    area_a = np.prod(a_xyxy[:, 2:] - a_xyxy[:, :2], axis=1)
    area_b = np.prod(b_xyxy[:, 2:] - b_xyxy[:, :2], axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    return inter / np.maximum(union, np.finfo(np.float64).tiny)


def nms(dets: Detections, iou_threshold: float = 0.5, class_agnostic: bool = True) -> Detections:
    """Kept boxes of `dets` in stable order; boxes of different classes never suppress each other unless
    `class_agnostic` (the default: a tile may call one aircraft "airplane" and "bird")."""
    if not 0.0 <= iou_threshold <= 1.0:
        raise DetectorError(f"nms iou_threshold must lie in [0, 1]; received {iou_threshold!r}")
    if len(dets) <= 1:
        return dets
    order = stable_order(dets)
    xyxy = dets.to_xyxy()[order]
    classes = dets.class_id[order]
    iou = iou_matrix(xyxy, xyxy)
    if not class_agnostic:
        iou = np.where(classes[:, None] == classes[None, :], iou, 0.0)
    alive = np.ones(len(order), dtype=bool)
    keep: list[int] = []
    for i in range(len(order)):
        if alive[i]:
            keep.append(i)
            alive &= ~(iou[i] > iou_threshold)
    return dets.filter(order[np.array(keep, dtype=np.intp)])
