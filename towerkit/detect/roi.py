"""Which box is the aircraft, and where it will be next: the one association / ROI predictor of detection.

towerkit positions one aircraft per camera, so every frame one box is chosen among the detections: the one nearest
where the aircraft should be (the previous choice moved by its last displacement) when it lies within `gate_px`
(growing with each frame the aircraft was missed), otherwise the highest score among those the backend lets start a
track (`DetectorInfo.continuation_score`: the contrast detector's blobs below the horizon only continue one). That
prediction is also ROI mode's hint: an aircraft on final moves a few pixels per frame, so after one full tiled pass
the next frames need only a small tile around it (`TilingConfig.roi_tile_px`, 256 px by default). Every other blob
(a bird, a cloud edge, sensor noise) is ignored, so false detections never keep a camera in slow full passes; when
the hint finds nothing the tiled detector runs a full pass in the same call, so a lost aircraft costs one slow
frame, never a dropped frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = ["BoxSelector", "RoiConfig"]


class RoiConfig(BaseModel):
    """How the detection stage follows the aircraft (detector.json's `roi`)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    gate_px: float = Field(60.0, gt=0)  # a box this close to the prediction continues the aircraft (any mode)
    #: After an aircraft has left the view, a new one is handed on once it has been seen in this many consecutive
    #: frames (within the gate): a lone false detection (sensor noise, a compression block) never is; the stream's
    #: first aircraft is handed on at once. 1 = always at once; None = what the backend's info asks for
    #: (`DetectorInfo.confirm_frames`: 2 for `contrast`).
    confirm_frames: int | None = Field(None, ge=1, le=30)
    full_every_n_frames: int = Field(0, ge=0)  # roi mode: a periodic full pass; 0: only at start and after a miss

    @model_validator(mode="before")
    @classmethod
    def _drop_unread_jump(cls, data: Any) -> Any:
        # bundles written before one stage served `towerkit detect` and the runtime carry max_jump_px, which the
        # runtime never read; they keep loading (and keep running as they did)
        if isinstance(data, dict) and "max_jump_px" in data:
            data = {k: v for k, v in data.items() if k != "max_jump_px"}
        return data


class BoxSelector:
    """Chooses the aircraft among one camera's detections and predicts its next box (the ROI hint); one per
    camera stream."""

    def __init__(self, gate_px: float = 60.0, acquire_min_score: float = 0.0, confirm_frames: int = 1) -> None:
        self.gate_px = float(gate_px)
        self.confirm_frames = int(confirm_frames)
        #: Without a box within the gate, only a detection scored at least this starts (or restarts) the aircraft
        #: (the backend's `DetectorInfo.continuation_score`).
        self.acquire_min_score = float(acquire_min_score)
        self.reset()

    def reset(self) -> None:
        """Forget the aircraft (a new clip, a camera move): the next choice is the highest score."""
        self.forget()
        self._followed = False  # an aircraft was handed on in this stream (re-acquisition then needs confirming)

    def forget(self) -> None:
        """Forget the followed aircraft (it has left the view) but not that there was one: right after an aircraft
        has gone, a new box is more likely a false alarm than another aircraft, so it is handed on only once it
        has been seen in `confirm_frames` consecutive frames (the stream's first acquisition at once)."""
        self._last: np.ndarray | None = None
        self._velocity = np.zeros(2)
        self._missed = 0
        self._seen = 0  # consecutive frames the followed box was seen (handed on from confirm_frames)
        self._path: list[np.ndarray] = []  # the latest continued centres (speed_px)

    def speed_px(self, frames: int = 30) -> float:
        """The followed aircraft's mean image speed (px a frame) over its latest `frames` continued frames, 0 until
        it has been followed that long (none followed, just acquired, or missed since)."""
        path = self._path[-(frames + 1):]
        if len(path) < frames + 1:
            return 0.0
        return float(np.linalg.norm(path[-1] - path[0]) / (len(path) - 1))

    def predict(self) -> np.ndarray | None:
        """Where the aircraft's box (x, y, w, h) should be in the next frame, or None without a track."""
        if self._last is None:
            return None
        predicted = self._last.copy()
        predicted[:2] += self._velocity * (1 + self._missed)
        return predicted

    def strays(self, boxes_xywh: np.ndarray, scores: np.ndarray) -> np.ndarray:
        """(k,) bool: the detections that may only continue the followed aircraft (scored below acquire_min_score:
        the contrast detector's ground blobs) and are not within the plain gate of its predicted box. Ground clutter
        is no detection of anything: the detection stage neither chooses nor reports these. The plain gate, not the
        one that grows while the aircraft is missed: a grown gate would reach whatever clutter is near."""
        boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
        weak = np.asarray(scores, dtype=np.float64).reshape(-1) < self.acquire_min_score
        if self.acquire_min_score <= 0.0 or not weak.any():
            return np.zeros(len(boxes), bool)
        predicted = self.predict()
        if predicted is None:
            return weak
        return weak & (np.linalg.norm(boxes[:, :2] - predicted[:2], axis=1) > self.gate_px)

    def choose(self, boxes_xywh: np.ndarray, scores: np.ndarray) -> int | None:
        """(k, 4) boxes and (k,) scores -> the index of the aircraft's box, or None (no box, or none within the
        gate and none allowed to start a track)."""
        boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        choice, continued = None, False
        predicted = self.predict()
        if predicted is not None and len(boxes):
            distance = np.linalg.norm(boxes[:, :2] - predicted[:2], axis=1)
            # the gate grows while the aircraft is missed; a stray (`strays`) continues nothing
            inside = np.flatnonzero(~self.strays(boxes, scores) & (distance <= self.gate_px * (1 + self._missed)))
            if len(inside):
                choice, continued = int(inside[np.argmin(distance[inside])]), True
        if choice is None:
            eligible = np.flatnonzero(scores >= self.acquire_min_score)
            if len(eligible) == 0:
                if self._seen < self._needed():
                    self.forget()  # a candidate not yet confirmed is dropped at its first miss
                else:
                    self._missed += 1
                return None
            choice = int(eligible[np.argmax(scores[eligible])])
        chosen = boxes[choice].copy()
        if continued and self._last is not None:
            self._velocity = (chosen[:2] - self._last[:2]) / (1 + self._missed)
            self._path = self._path[-64:] + [chosen[:2].copy()] if self._missed == 0 else [chosen[:2].copy()]
        else:
            self._velocity = np.zeros(2)
            self._path = [chosen[:2].copy()]
        self._last, self._missed = chosen, 0
        self._seen = self._seen + 1 if continued else 1
        if self._seen < self._needed():
            return None
        self._followed = True
        return choice

    def _needed(self) -> int:
        return self.confirm_frames if self._followed else 1
