"""`Detections`: boxes from one frame as validated, read-only parallel numpy arrays.

Every detector returns one, tiling merges them and the CSV writer reads them, so the checks live here once
(shapes, finite values, positive sizes) and everything downstream trusts the types. The arrays are copies marked
read-only: a caller can neither change a detector's result behind its back nor have its own arrays changed.

Box convention (docs/CONVENTIONS.md section 5): `xywh` is centre x, centre y, width, height in full-frame pixels of the
camera, pixel (0, 0) being the centre of the top-left pixel.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from towerkit.errors import DetectorError

__all__ = ["Detections", "centres_inside"]


def centres_inside(xywh: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """(N,) bool: box centres inside a width x height image, pixel centres 0 .. size - 1 with half a pixel of slack
    (the image's outer edge). Used wherever boxes are kept or dropped by where they are (tiling, the runtime guard)."""
    x, y = xywh[:, 0], xywh[:, 1]
    return (x >= -0.5) & (x <= width_px - 0.5) & (y >= -0.5) & (y <= height_px - 0.5)


def _frozen(array: Any, dtype: type, shape_tail: tuple[int, ...], field: str) -> np.ndarray:
    """Copy `array` into a fresh read-only array of `dtype`; reject wrong shapes with the shape received."""
    out = np.array(array, dtype=dtype, copy=True)
    if out.size == 0:
        out = out.reshape((0, *shape_tail))
    if out.ndim != 1 + len(shape_tail) or out.shape[1:] != shape_tail:
        want = "(N" + "".join(f", {n}" for n in shape_tail) + ")"
        raise DetectorError(f"Detections.{field} must have shape {want}; received shape {np.shape(array)}")
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Detections:
    """N boxes of one frame: `xywh` float64 (N, 4), `score` float32 (N,), `class_id` int32 (N,)."""

    xywh: np.ndarray
    score: np.ndarray
    class_id: np.ndarray

    def __init__(self, xywh: Any, score: Any | None = None, class_id: Any | None = None) -> None:
        boxes = _frozen(xywh, np.float64, (4,), "xywh")
        n = boxes.shape[0]
        scores = _frozen(np.ones(n) if score is None else score, np.float32, (), "score")
        classes = _frozen(np.zeros(n) if class_id is None else class_id, np.int32, (), "class_id")
        if scores.shape[0] != n or classes.shape[0] != n:
            raise DetectorError(
                f"Detections arrays must be parallel; received {n} boxes, {scores.shape[0]} scores, "
                f"{classes.shape[0]} class ids"
            )
        if not (np.isfinite(boxes).all() and np.isfinite(scores).all()):
            raise DetectorError("Detections boxes and scores must be finite; received NaN or inf")
        if n and (boxes[:, 2:] <= 0).any():
            bad = boxes[(boxes[:, 2:] <= 0).any(axis=1)][0]
            raise DetectorError(f"Detections box sizes must be positive; received w, h = {bad[2]:g}, {bad[3]:g}")
        object.__setattr__(self, "xywh", boxes)
        object.__setattr__(self, "score", scores)
        object.__setattr__(self, "class_id", classes)

    # construction -------------------------------------------------------------------------------------------
    @classmethod
    def empty(cls) -> Detections:
        """No boxes (what a detector returns for a frame without aircraft)."""
        return cls(np.zeros((0, 4)))

    @classmethod
    def from_xyxy(cls, xyxy: Any, score: Any | None = None, class_id: Any | None = None) -> Detections:
        """Build from corner boxes `(x0, y0, x1, y1)` in pixels."""
        corners = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
        xywh = np.column_stack([(corners[:, :2] + corners[:, 2:]) / 2, corners[:, 2:] - corners[:, :2]])
        return cls(xywh, score, class_id)

    @classmethod
    def concatenate(cls, parts: Sequence[Detections]) -> Detections:
        """All boxes of `parts`, in order (tile results into one frame result)."""
        if not parts:
            return cls.empty()
        return cls(
            np.concatenate([p.xywh for p in parts]),
            np.concatenate([p.score for p in parts]),
            np.concatenate([p.class_id for p in parts]),
        )

    # views --------------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.xywh.shape[0])

    def __repr__(self) -> str:
        return f"Detections(n={len(self)})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Detections):
            return NotImplemented
        return (
            np.array_equal(self.xywh, other.xywh)
            and np.array_equal(self.score, other.score)
            and np.array_equal(self.class_id, other.class_id)
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays: equality by value, not hashable

    def to_xyxy(self) -> np.ndarray:
        """Corner boxes `(x0, y0, x1, y1)` float64 (N, 4), a fresh writable array."""
        half = self.xywh[:, 2:] / 2
        return np.column_stack([self.xywh[:, :2] - half, self.xywh[:, :2] + half])

    def filter(self, mask: Any) -> Detections:
        """The boxes where the boolean `mask` (N,) is true, or those at the integer indices `mask`."""
        index = np.asarray(mask)
        if index.dtype == bool and index.shape != (len(self),):
            raise DetectorError(f"Detections.filter mask must have shape ({len(self)},); received {index.shape}")
        return Detections(self.xywh[index], self.score[index], self.class_id[index])

    def shifted(self, dx: float, dy: float) -> Detections:
        """The same boxes moved by (dx, dy) pixels (tile coordinates to frame coordinates)."""
        return Detections(self.xywh + np.array([dx, dy, 0.0, 0.0]), self.score, self.class_id)

    def scaled(self, s: float) -> Detections:
        """Centres and sizes multiplied by `s` (a downsampled tile back to full resolution)."""
        if not (np.isfinite(s) and s > 0):
            raise DetectorError(f"Detections.scaled factor must be a positive number; received {s!r}")
        return Detections(self.xywh * float(s), self.score, self.class_id)
