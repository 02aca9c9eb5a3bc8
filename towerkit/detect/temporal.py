"""Temporal integration: detect on the mean of the last N frames of a fixed camera.

A distant airliner on final barely moves in a tower camera's image (a fraction of a pixel per frame at 30 fps,
even at 2 NM), while sensor noise is new in every frame; so the mean of the last N frames keeps the aircraft's
contrast and divides the noise by about sqrt(N). At 8-10 NM by day that contrast is a few grey levels, which is
the difference between seeing the aircraft and not. The price is a lag of (N - 1) / 2 frames in position (well
under 0.5 px for N = 4 here) and ~5 ms per 1920 x 1080 frame. The mean is a running sum of the last N frames in
uint16, rounded back to uint8, so the wrapped detector sees an ordinary frame.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from towerkit.detect.detections import Detections
from towerkit.detect.protocol import Detector, DetectorInfo, check_frame
from towerkit.errors import DetectorError

__all__ = ["TemporalMean"]


class TemporalMean:
    """A stateful `Detector` (one per video stream): `detector` applied to the mean of the last `frames` frames."""

    def __init__(self, detector: Detector, frames: int = 4) -> None:
        if not 1 <= int(frames) <= 64:
            raise DetectorError(f"temporal mean over {frames!r} frames: use 1 (off) to 64")
        self.detector = detector
        self.frames = int(frames)
        inner = detector.info
        self.info = DetectorInfo(name=f"mean{self.frames}-{inner.name}", version=inner.version,
                                 input_size_px=inner.input_size_px, wants_tiling=inner.wants_tiling)
        self.reset()

    def reset(self) -> None:
        """Forget the past frames (a new clip, a camera move)."""
        self._recent: deque[np.ndarray] = deque()
        self._sum: np.ndarray | None = None

    def mean_frame(self, frame: np.ndarray) -> np.ndarray:
        """Add `frame` to the window and return the window's mean (uint8, a new array)."""
        import cv2

        check_frame(frame)
        if self._sum is None or self._sum.shape != frame.shape:
            self.reset()
            self._sum = np.zeros(frame.shape, dtype=np.uint16)
        own = frame.copy()  # the caller may reuse its buffer (video readers do)
        cv2.add(self._sum, own, dst=self._sum, dtype=cv2.CV_16U)
        self._recent.append(own)
        if len(self._recent) > self.frames:
            cv2.subtract(self._sum, self._recent.popleft(), dst=self._sum, dtype=cv2.CV_16U)
        return cv2.convertScaleAbs(self._sum, alpha=1.0 / len(self._recent))

    def __call__(self, frame: np.ndarray) -> Detections:
        return self.detector(self.mean_frame(frame))
