"""Temporal integration: detect on a running mean of the recent frames of a fixed camera.

A distant airliner on final barely moves in a tower camera's image (a fraction of a pixel per frame at 30 fps,
even at 2 NM), while sensor noise is new in every frame; so a running mean keeps the aircraft's contrast and
divides the noise by about sqrt(N). At 8-10 NM by day that contrast is a few grey levels, which is the difference
between seeing the aircraft and not. The mean is exponential with alpha = 2 / (N + 1), which has the noise
variance of an N-frame mean and the same lag, (N - 1) / 2 frames (well under 0.5 px for N = 4 here), and costs
two passes over the frame (~3.5 ms at 1920 x 1080, float32 accumulator, rounded back to uint8 so the wrapped
detector sees an ordinary frame).
"""

from __future__ import annotations

import numpy as np

from towerkit.detect.protocol import check_image
from towerkit.errors import DetectorError

__all__ = ["RunningMean"]


class RunningMean:
    """The running mean of about the last `frames` frames of one video stream (1 = the frame itself): applied by
    the detection stage (`towerkit.detect.stage`) before its backend sees the frame."""

    def __init__(self, frames: int = 4) -> None:
        if not 1 <= int(frames) <= 64:
            raise DetectorError(f"temporal mean over {frames!r} frames: use 1 (off) to 64")
        self.frames = int(frames)
        self.reset()

    def reset(self) -> None:
        """Forget the past frames (a new clip, a camera move)."""
        self._mean: np.ndarray | None = None

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """Fold `image` into the running mean and return the mean (uint8, a new array)."""
        import cv2

        check_image(image)
        if self._mean is None or self._mean.shape != image.shape:
            self._mean = image.astype(np.float32)
        else:
            cv2.accumulateWeighted(image, self._mean, 2.0 / (self.frames + 1))
        return cv2.convertScaleAbs(self._mean)

