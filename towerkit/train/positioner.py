"""Inference with a trained run directory: boxes per camera -> WGS84 position (torch; the ONNX bundle is separate).

Example::

    from towerkit.train import Positioner

    positioner = Positioner.load("runs/wsss")
    position = positioner.predict({"wsss-cam1": (1010.2, 533.0, 9.1, 3.4), "wsss-cam2": None})
    print(position.lat_deg, position.lon_deg, position.cameras_used)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from towerkit.camera.usable import usable_views
from towerkit.data import FrameSets
from towerkit.descriptors import Airport, Camera
from towerkit.errors import DataError, ModelMismatchError
from towerkit.geo import RunwayFrame
from towerkit.model import PositionModel
from towerkit.train.checkpoint import RunConfig, load_run

Box = tuple[float, float, float, float]


@dataclass(frozen=True)
class Position:
    """One frame-set's estimate. h_ell_m is None unless the model was trained `with_height`."""

    lat_deg: float
    lon_deg: float
    h_ell_m: float | None
    cameras_used: tuple[str, ...]


@dataclass(frozen=True)
class PositionBatch:
    """Parallel (B,) arrays; rows without any camera are NaN. Runway-frame metres alongside WGS84 degrees."""

    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_ell_m: np.ndarray | None
    along_m: np.ndarray
    cross_m: np.ndarray
    up_m: np.ndarray | None
    n_cameras: np.ndarray


class Positioner:
    """A loaded model with its runway frame; camera slots are `camera_ids` (sorted)."""

    def __init__(self, model: PositionModel, config: RunConfig) -> None:
        self.model = model.eval()
        self.config = config
        self.frame = RunwayFrame.of(config.airport_descriptor(), config.airport.runway)

    @classmethod
    def load(
        cls, run_dir: Path | str, cameras: Iterable[Camera] | None = None, airport: Airport | None = None
    ) -> "Positioner":
        """Load and verify a run directory (and, when given, that it belongs to these cameras and airport)."""
        model, config = load_run(run_dir, cameras=cameras, airport=airport)
        return cls(model, config)

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return self.model.camera_ids

    @property
    def with_height(self) -> bool:
        return self.config.with_height

    def predict(self, boxes_by_camera: Mapping[str, Box | None]) -> Position:
        """One frame-set: camera id -> box (x, y, w, h) in that camera's full-frame pixels, or None when missed."""
        unknown = sorted(set(boxes_by_camera) - set(self.camera_ids))
        if unknown:
            raise ModelMismatchError(f"model has no camera {unknown} (its cameras: {list(self.camera_ids)})")
        boxes = np.zeros((1, len(self.camera_ids), 4), dtype=np.float32)
        mask = np.zeros((1, len(self.camera_ids)), dtype=bool)
        for i, camera_id in enumerate(self.camera_ids):
            box = boxes_by_camera.get(camera_id)
            if box is None:
                continue
            values = tuple(float(v) for v in box)
            if len(values) != 4 or not all(math.isfinite(v) for v in values) or values[2] <= 0 or values[3] <= 0:
                raise DataError(f"camera {camera_id}: box must be finite (x, y, w, h) with w, h > 0 (got {box})")
            boxes[0, i], mask[0, i] = values, True
        if not mask.any():
            raise DataError(f"no camera detected the aircraft in this frame-set (got {dict(boxes_by_camera)})")
        batch = self.predict_batch(boxes, mask)
        used = tuple(c for c, m in zip(self.camera_ids, self.usable(boxes, mask)[0]) if m)
        h_ell = None if batch.h_ell_m is None else float(batch.h_ell_m[0])
        return Position(float(batch.lat_deg[0]), float(batch.lon_deg[0]), h_ell, used)

    def usable(self, boxes_px: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The detected views the estimator reads (each camera's usable range, towerkit.camera.usable)."""
        return usable_views(boxes_px, mask, [c.min_box_width_px for c in self.model.cameras])

    def predict_batch(self, boxes_px: np.ndarray, mask: np.ndarray, batch_size: int = 8192) -> PositionBatch:
        """(B, N, 4) pixel boxes in `camera_ids` order and (B, N) detected mask -> PositionBatch."""
        boxes = np.asarray(boxes_px, dtype=np.float32)
        present = np.asarray(mask, dtype=bool)
        n_slots = len(self.camera_ids)
        if boxes.ndim != 3 or boxes.shape[1:] != (n_slots, 4) or present.shape != boxes.shape[:2]:
            raise DataError(
                f"expected boxes (B, {n_slots}, 4) and mask (B, {n_slots}) for cameras {list(self.camera_ids)} "
                f"(got {boxes.shape} and {present.shape})"
            )
        boxes = np.where(present[..., None], boxes, 0.0).astype(np.float32)
        if not np.isfinite(boxes).all():
            raise DataError("detected boxes must be finite")
        present = self.usable(boxes, present)
        out = []
        with torch.inference_mode():
            for start in range(0, len(boxes), batch_size):
                stop = start + batch_size
                out.append(self.model.estimate_m(torch.from_numpy(boxes[start:stop]), torch.from_numpy(present[start:stop])))
        runway_m = torch.cat(out).numpy() if out else np.zeros((0, self.model.config.n_outputs))
        runway_m[~present.any(axis=1)] = np.nan
        along, cross = runway_m[:, 0], runway_m[:, 1]
        up = runway_m[:, 2] if self.with_height else None
        lat, lon, h_ell = self.frame.runway_to_geodetic(along, cross, up if up is not None else np.zeros_like(along))
        return PositionBatch(
            lat_deg=np.asarray(lat), lon_deg=np.asarray(lon), h_ell_m=np.asarray(h_ell) if up is not None else None,
            along_m=along, cross_m=cross, up_m=up, n_cameras=present.sum(axis=1),
        )

    def predict_frame_sets(self, frames: FrameSets, cameras: Sequence[str] | None = None) -> PositionBatch:
        """Predict a dataset's frame-sets (re-slotted onto this model's cameras; `cameras` limits which are used)."""
        slotted = frames.select_cameras(self.camera_ids)
        mask = slotted.detected.copy()
        if cameras is not None:
            unknown = sorted(set(cameras) - set(self.camera_ids))
            if unknown:
                raise ModelMismatchError(f"model has no camera {unknown} (its cameras: {list(self.camera_ids)})")
            mask &= np.isin(np.asarray(self.camera_ids), list(cameras))[None, :]
        return self.predict_batch(np.nan_to_num(slotted.boxes_px, nan=0.0), mask)
