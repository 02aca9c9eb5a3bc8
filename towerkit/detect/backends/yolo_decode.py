"""Decode the raw output of a YOLO ONNX export into boxes, whatever the export's layout (pure numpy).

Layouts, told apart by the output's shape:
- "e2e"  YOLOv7 end-to-end (NMS inside the graph): (N, 7) rows [batch, x0, y0, x1, y1, class, score];
- "v5"   YOLOv5 / YOLOv7 grid: (1, N, 5 + C) rows [cx, cy, w, h, objectness, C class probabilities];
- "v8"   YOLOv8 / YOLO11: (1, 4 + C, N) columns [cx, cy, w, h, C class scores] (no objectness).
Rule (`detect_layout`): a 2-D output with 7 columns is e2e. A 3-D output (1, A, B) is v8 when A < B and v5 when
A > B: real exports have thousands of candidate boxes and at most a few hundred attributes, so the attribute axis
is the shorter one. When `num_classes` is known it decides instead (v5 needs B == 5 + C, v8 needs A == 4 + C).
Equal axes, or both rules matching, is ambiguous: DetectorError asks for the `layout` setting.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from towerkit.errors import DetectorError

__all__ = ["LAYOUTS", "decode", "detect_layout"]

LAYOUTS = ("e2e", "v5", "v8")


def detect_layout(shape: Sequence[int], num_classes: int | None = None) -> str:
    """The layout of an output of this shape (see the module docstring for the rule)."""
    shape = tuple(int(n) for n in shape)
    if len(shape) == 2 and shape[1] == 7:
        return "e2e"
    if len(shape) != 3 or shape[0] != 1:
        raise DetectorError(f"YOLO output of shape {shape} is none of (N, 7), (1, N, 5+C), (1, 4+C, N); "
                            "check the export (batch size 1) or choose the output with output_name")
    a, b = shape[1], shape[2]
    if num_classes is not None:
        v5, v8 = b == 5 + num_classes, a == 4 + num_classes
        if v5 != v8:
            return "v5" if v5 else "v8"
        reason = "both (1, N, 5+C) and (1, 4+C, N) fit" if v5 else "neither (1, N, 5+C) nor (1, 4+C, N) fits"
        raise DetectorError(f"YOLO output of shape {shape} with num_classes={num_classes}: {reason}; "
                            "set layout=v5 or layout=v8")
    if a < b and a >= 5:
        return "v8"
    if b < a and b >= 6:
        return "v5"
    raise DetectorError(f"YOLO output of shape {shape} is ambiguous (the attribute axis is not the shorter one); "
                        "set layout=v5 or layout=v8, or num_classes")


def _best_class(scores: np.ndarray, classes: Sequence[int] | None) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the best allowed class and its score."""
    if classes is not None:
        allowed = [c for c in classes if 0 <= c < scores.shape[1]]
        if not allowed:
            return np.zeros(len(scores), np.int64), np.zeros(len(scores), np.float32)
        sub = scores[:, allowed]
        pick = sub.argmax(axis=1)
        return np.asarray(allowed)[pick], sub[np.arange(len(sub)), pick]
    pick = scores.argmax(axis=1)
    return pick, scores[np.arange(len(scores)), pick]


def decode(output: np.ndarray, layout: str, score_threshold: float, classes: Sequence[int] | None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(xywh (N, 4) in continuous input coordinates, score (N,), class (N,)) of the candidates scoring at least
    `score_threshold` in one of `classes` (None: any class). No NMS here."""
    out = np.asarray(output, dtype=np.float32)
    if layout == "e2e":
        rows = out.reshape(-1, 7)
        rows = rows[rows[:, 0] == 0]  # batch 0
        x0, y0, x1, y1 = rows[:, 1:5].T
        xywh = np.column_stack([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0])
        cls, score = rows[:, 5].astype(np.int64), rows[:, 6]
        keep = score >= score_threshold
        if classes is not None:
            keep &= np.isin(cls, list(classes))
    elif layout in ("v5", "v8"):
        rows = out[0] if layout == "v5" else out[0].T
        offset = 5 if layout == "v5" else 4
        if rows.shape[1] <= offset:
            raise DetectorError(f"YOLO output rows have {rows.shape[1]} values; layout {layout} needs more than "
                                f"{offset} (boxes, {'objectness, ' if offset == 5 else ''}class scores)")
        cls_scores = rows[:, offset:]
        if layout == "v5":
            cls_scores = cls_scores * rows[:, 4:5]
        cls, score = _best_class(cls_scores, classes)
        xywh = rows[:, :4]
        keep = score >= score_threshold
    else:
        raise DetectorError(f"unknown YOLO layout {layout!r}; use one of {', '.join(LAYOUTS)} or auto")
    keep &= (xywh[:, 2] > 0) & (xywh[:, 3] > 0) & np.isfinite(xywh).all(axis=1) & np.isfinite(score)
    return xywh[keep].astype(np.float64), score[keep].astype(np.float32), cls[keep].astype(np.int32)
