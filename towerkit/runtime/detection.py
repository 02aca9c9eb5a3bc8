"""Per-camera detection for the runtime: the bundle's backend behind tiling / ROI tracking, and the choice of
the one box per camera that the position model gets.

Each camera gets its own detector stack (ROI trackers keep per-video state). The backend comes from the
entry-point registry by name, exactly as `detector.json` names it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from towerkit.bundle.detector import DetectorSpec
from towerkit.detect.detections import Detections

DetectFn = Callable[[np.ndarray], Detections]


def camera_detector(spec: DetectorSpec, camera_id: str) -> DetectFn:
    """The detection stack of one camera: backend, then tiling (mode tiled/roi), then ROI tracking (mode roi);
    `auto` tiles only backends whose info asks for it (as `towerkit detect --mode auto`)."""
    from towerkit.detect.registry import create_detector
    from towerkit.detect.roi import RoiTracker
    from towerkit.detect.tiling import TiledDetector

    backend: Any = create_detector(spec.backend, **spec.settings_for(camera_id))
    mode = spec.mode
    if mode == "auto":
        mode = "tiled" if getattr(backend.info, "wants_tiling", False) else "direct"
    if mode == "direct":
        return backend
    tiled = TiledDetector(backend, spec.tiling)
    return tiled if mode == "tiled" else RoiTracker(tiled, spec.roi)


def last_pass(detector: DetectFn) -> str:
    """"roi", "full" or "direct": what the detector's latest call ran (for per-stage timings)."""
    return str(getattr(detector, "last_pass", "direct"))


class BoxSelector:
    """Chooses the aircraft among one camera's detections: the box nearest the previous choice when it lies
    within `gate_px` (growing with each frame the aircraft was missed), otherwise the highest score."""

    def __init__(self, gate_px: float = 60.0) -> None:
        self.gate_px = float(gate_px)
        self._last: np.ndarray | None = None
        self._missed = 0

    def choose(self, boxes_xywh: np.ndarray, scores: np.ndarray) -> np.ndarray | None:
        """(k, 4) boxes and (k,) scores -> the chosen (4,) box (a copy), or None when k == 0."""
        boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
        if len(boxes) == 0:
            self._missed += 1
            return None
        choice = int(np.argmax(np.asarray(scores)))
        if self._last is not None:
            distance = np.linalg.norm(boxes[:, :2] - self._last[:2], axis=1)
            nearest = int(np.argmin(distance))
            if distance[nearest] <= self.gate_px * (1 + self._missed):
                choice = nearest
        self._last = boxes[choice].copy()
        self._missed = 0
        return self._last.copy()
