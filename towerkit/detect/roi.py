"""ROI mode: detect only around where the aircraft will be, predicted from the previous frames.

An aircraft on final moves a few pixels per frame, so after one full tiled pass the next frames need only a small
tile around each predicted position (`TilingConfig.roi_tile_px`, 256 px by default): a fraction of the full pass's
cost. A constant-velocity prediction from the last two matched positions keeps the tile centred. Whenever a hint
finds nothing the tiled detector falls back to a full pass in the same call, so a lost aircraft costs one slow frame,
never a dropped track; `full_every_n_frames` adds a periodic full pass that picks up aircraft entering the view.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.detect.detections import Detections
from towerkit.detect.protocol import DetectorInfo
from towerkit.detect.tiling import TiledDetector

__all__ = ["RoiTracker", "RoiTrackerConfig"]


class RoiTrackerConfig(BaseModel):
    """Prediction and re-acquisition settings of `RoiTracker`."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    full_every_n_frames: int = Field(0, ge=0)  # 0: full passes only at start and after a miss
    max_jump_px: float = Field(40.0, gt=0)  # a detection this close to a previous one continues it (velocity)


class RoiTracker:
    """A stateful `Detector`: wraps a `TiledDetector` and feeds it the predicted positions; one per video."""

    def __init__(self, tiled: TiledDetector, config: RoiTrackerConfig | None = None) -> None:
        self.tiled = tiled
        self.config = config or RoiTrackerConfig()
        self.info = DetectorInfo(name=f"roi-{tiled.info.name}", version=tiled.info.version)
        self.reset()

    def reset(self) -> None:
        """Forget the tracks (a new video, a camera jump): the next call runs a full pass."""
        self._boxes = np.zeros((0, 4))
        self._velocity = np.zeros((0, 2))
        self._frames = 0

    def predict(self) -> np.ndarray:
        """Predicted (x, y, w, h) of every tracked aircraft in the next frame, (N, 4)."""
        predicted = self._boxes.copy()
        predicted[:, :2] += self._velocity
        return predicted

    def __call__(self, frame: np.ndarray) -> Detections:
        every = self.config.full_every_n_frames
        periodic_full = every > 0 and self._frames % every == 0
        hints = None if periodic_full or len(self._boxes) == 0 else [tuple(b) for b in self.predict()]
        dets = self.tiled.detect(frame, hints=hints)
        self._update(dets)
        self._frames += 1
        return dets

    @property
    def last_pass(self) -> str:
        """"roi" or "full": what the latest call ran."""
        return self.tiled.last_pass

    def _update(self, dets: Detections) -> None:
        new = dets.xywh.copy()
        velocity = np.zeros((len(new), 2))
        if len(self._boxes) and len(new):
            predicted = self.predict()
            dist = np.linalg.norm(new[:, None, :2] - predicted[None, :, :2], axis=2)
            nearest = dist.argmin(axis=1)
            matched = dist[np.arange(len(new)), nearest] <= self.config.max_jump_px
            velocity[matched] = new[matched, :2] - self._boxes[nearest[matched], :2]
        self._boxes, self._velocity = new, velocity
