"""Per-camera detection for the runtime: the bundle's backend behind tiling, ROI around the aircraft, and the
choice of the one box per camera that the position model gets.

The runtime follows one aircraft, so ROI mode looks only around where *that* aircraft will be: the box chosen in
the previous frame moved by its last displacement. Every other blob (a bird, a cloud edge, sensor noise) is
ignored, so false detections never keep a camera in slow full-frame passes; a miss costs one full tiled pass
(the paper's six tiles plus the second pass) in the same call, never a dropped frame. The backend comes from the
entry-point registry by name, exactly as `detector.json` names it; each camera gets its own instance, and its
own running mean of frames when the spec or the backend asks for one (`temporal_frames`: 6 for `contrast`, the
same default `towerkit detect` uses).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from towerkit.bundle.detector import DetectorSpec
from towerkit.detect.detections import Detections


class BoxSelector:
    """Chooses the aircraft among one camera's detections: the box nearest the predicted position (the last
    choice moved by its last displacement) when it lies within `gate_px` (growing with each frame the aircraft
    was missed), otherwise the highest score."""

    def __init__(self, gate_px: float = 60.0) -> None:
        self.gate_px = float(gate_px)
        self._last: np.ndarray | None = None
        self._velocity = np.zeros(2)
        self._missed = 0

    def predict(self) -> np.ndarray | None:
        """Where the aircraft's box (x, y, w, h) should be in the next frame, or None without a track."""
        if self._last is None:
            return None
        predicted = self._last.copy()
        predicted[:2] += self._velocity * (1 + self._missed)
        return predicted

    def choose(self, boxes_xywh: np.ndarray, scores: np.ndarray) -> np.ndarray | None:
        """(k, 4) boxes and (k,) scores -> the chosen (4,) box (a copy), or None when k == 0."""
        boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
        if len(boxes) == 0:
            self._missed += 1
            return None
        choice, continued = int(np.argmax(np.asarray(scores))), False
        predicted = self.predict()
        if predicted is not None:
            distance = np.linalg.norm(boxes[:, :2] - predicted[:2], axis=1)
            nearest = int(np.argmin(distance))
            if distance[nearest] <= self.gate_px * (1 + self._missed):
                choice, continued = nearest, True
        chosen = boxes[choice].copy()
        if continued and self._last is not None:
            self._velocity = (chosen[:2] - self._last[:2]) / (1 + self._missed)
        else:
            self._velocity = np.zeros(2)
        self._last, self._missed = chosen, 0
        return chosen.copy()


class CameraDetector:
    """One camera's detection stage: frame -> (all detections, the chosen aircraft box or None)."""

    def __init__(self, backend: Any, spec: DetectorSpec, gate_px: float = 60.0) -> None:
        from towerkit.detect.run import backend_temporal_frames
        from towerkit.detect.temporal import RunningMean
        from towerkit.detect.tiling import TiledDetector

        mode = spec.mode
        if mode == "auto":
            mode = "tiled" if getattr(getattr(backend, "info", None), "wants_tiling", False) else "direct"
        self.mode = mode
        self.backend = backend
        self.tiled = TiledDetector(backend, spec.tiling) if mode in ("tiled", "roi") else None
        self.full_every = spec.roi.full_every_n_frames
        self.selector = BoxSelector(gate_px)
        self.last_pass = "none"
        self._frames = 0
        frames = backend_temporal_frames(backend, spec.temporal_frames)
        self.temporal = RunningMean(frames) if frames > 1 else None

    def __call__(self, frame: np.ndarray) -> tuple[Detections, np.ndarray | None]:
        if self.temporal is not None:
            frame = self.temporal(frame)
        if self.tiled is None:
            found, self.last_pass = self.backend(frame), "direct"
        else:
            hint = self.selector.predict() if self.mode == "roi" else None
            periodic = self.full_every > 0 and self._frames % self.full_every == 0
            found = self.tiled.detect(frame, hints=None if hint is None or periodic else [tuple(hint)])
            self.last_pass = self.tiled.last_pass
        self._frames += 1
        return found, self.selector.choose(found.xywh, found.score)


def camera_detector(spec: DetectorSpec, camera_id: str, gate_px: float = 60.0) -> CameraDetector:
    """The detection stage of one camera, with the backend `spec` names built with that camera's settings."""
    from towerkit.detect.registry import create_detector

    return CameraDetector(create_detector(spec.backend, **spec.settings_for(camera_id)), spec, gate_px)
