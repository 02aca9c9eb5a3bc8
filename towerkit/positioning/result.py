"""What every positioner returns: runway-frame metres and the cameras the estimator read.

Why one type: the torch positioner (training, evaluation) and the ONNX positioner (the tower) do one job, and every
consumer (the track filter, the evaluation's scoring, the runtime's rows) works in the runway frame; WGS84 is computed
once, where a position leaves the system (a runtime sink, a report's latitude/longitude columns).

Shapes: B frame-sets, N camera slots (`camera_ids`, sorted), D = 2 (along, cross) or 3 (with up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RunwayPosition:
    """One frame-set's estimate: along_m, cross_m, up_m (None for a model without height) in the runway frame
    (docs/ARCHITECTURE.md), and the cameras it used. Not located (NaN metres, no cameras) when none was usable."""

    along_m: float
    cross_m: float
    up_m: float | None
    cameras_used: tuple[str, ...]

    @property
    def located(self) -> bool:
        return bool(self.cameras_used) and math.isfinite(self.along_m) and math.isfinite(self.cross_m)

    @property
    def runway_m(self) -> np.ndarray:
        """(D,) along, cross[, up] as the track filter takes them."""
        return np.array([self.along_m, self.cross_m] + ([] if self.up_m is None else [self.up_m]))


@dataclass(frozen=True)
class RunwayPositions:
    """B frame-sets' estimates: runway_m (B, D) float64 metres (NaN rows where no camera was used) and used (B, N),
    the views the estimator read (detected boxes within their camera's usable range, towerkit.camera.usable)."""

    camera_ids: tuple[str, ...]
    runway_m: np.ndarray
    used: np.ndarray

    def __post_init__(self) -> None:
        if self.runway_m.ndim != 2 or self.runway_m.shape[1] not in (2, 3):
            raise ValueError(f"runway_m must be (B, 2 or 3), got {self.runway_m.shape}")
        if self.used.shape != (self.runway_m.shape[0], len(self.camera_ids)):
            raise ValueError(f"used must be (B, {len(self.camera_ids)}), got {self.used.shape}")

    def __len__(self) -> int:
        return int(self.runway_m.shape[0])

    @property
    def with_height(self) -> bool:
        return self.runway_m.shape[1] == 3

    @property
    def along_m(self) -> np.ndarray:
        return self.runway_m[:, 0]

    @property
    def cross_m(self) -> np.ndarray:
        return self.runway_m[:, 1]

    @property
    def up_m(self) -> np.ndarray | None:
        return self.runway_m[:, 2] if self.with_height else None

    @property
    def located(self) -> np.ndarray:
        """(B,) frame-sets with an estimate."""
        return self.used.any(axis=1)

    @property
    def n_cameras(self) -> np.ndarray:
        """(B,) how many cameras each estimate used."""
        return self.used.sum(axis=1)

    def __getitem__(self, index: int) -> RunwayPosition:
        row = self.runway_m[index]
        cameras = tuple(c for c, u in zip(self.camera_ids, self.used[index]) if u)
        return RunwayPosition(float(row[0]), float(row[1]), float(row[2]) if self.with_height else None, cameras)
