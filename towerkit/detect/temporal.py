"""Temporal integration: detect on the mean of the latest frames of a fixed camera, computed only where it is read.

A distant airliner on final barely moves in a tower camera's image (a fraction of a pixel per frame at 30 fps,
even at 2 NM), while sensor noise is new in every frame; so the mean of the last N frames keeps the aircraft's
contrast and divides the noise variance by N (lag (N - 1) / 2 frames, well under 0.5 px here). At 8-10 NM by day
that contrast is a few grey levels, which is the difference between seeing the aircraft and not.

Why a mean over a ring of frames and not an exponential mean: an exponential mean must fold every pixel of every
frame in (two passes over a whole 1080p BGR frame, ~4.5 ms, while an ROI pass reads one 256-px window, 3 % of it).
The mean of the last N frames can be evaluated for any window from the frames themselves, exactly: `push` copies
the frame into a preallocated ring and returns a `MeanFrame`, whose `window` / `full` compute the mean (integer sum,
rounded) only over what the detector reads. Pixelwise, so a window of the full mean and the mean of the window are
the same bits. For a backend that reads grey (`DetectorInfo.accepts_grey`) the mean is of the grey frames; BGR
frames are converted window by window (never the whole frame), grey frames (decoded to grey,
`towerkit.detect.decode`) are used as they are.
"""

from __future__ import annotations

import numpy as np

from towerkit.detect.protocol import check_image
from towerkit.errors import DetectorError

__all__ = ["MeanFrame", "RunningMean"]


class MeanFrame:
    """The mean of a `RunningMean`'s latest frames, evaluated on demand (valid until the next `push`)."""

    def __init__(self, ring: np.ndarray, count: int, grey: bool, full_out: np.ndarray,
                 index: tuple[int, ...] | None = None) -> None:
        self._ring, self._count, self._grey = ring, count, grey
        #: The ring slots averaged (the latest `count` frames; any order, the sum is exact).
        self._index = tuple(range(count)) if index is None else tuple(index)
        self._count = len(self._index)
        self._frame_grey = ring.ndim == 3  # (N, H, W): the ring already holds grey frames
        self._full_out = full_out
        self._full: np.ndarray | None = None
        height, width = ring.shape[1:3]
        self.shape: tuple[int, ...] = (height, width) if grey or self._frame_grey else (height, width, 3)
        self.dtype = np.dtype(np.uint8)
        self.ndim = len(self.shape)

    def region(self, x0: int, y0: int, x1: int, y1: int, out: np.ndarray | None = None) -> np.ndarray:
        """The mean over rows y0:y1, columns x0:x1 (inside the frame), uint8."""
        frames = [self._ring[i, y0:y1, x0:x1] for i in self._index]
        if self._grey and not self._frame_grey:
            import cv2

            frames = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
        total = np.zeros(frames[0].shape, np.uint16)
        for frame in frames:
            np.add(total, frame, out=total, casting="unsafe")
        total += self._count // 2  # round(sum / count), halves up: integer arithmetic, exact
        total //= self._count
        if out is None:
            return total.astype(np.uint8)
        np.copyto(out, total, casting="unsafe")
        return out

    def window(self, x0: int, y0: int, side: int) -> np.ndarray:
        """The `side` square at (x0, y0) like `towerkit.detect.tiling.crop_window`: black where it leaves the frame."""
        if self._full is not None:
            from towerkit.detect.tiling import crop_window

            return crop_window(self._full, x0, y0, side)
        h, w = self.shape[:2]
        xs, ys, xe, ye = max(x0, 0), max(y0, 0), min(x0 + side, w), min(y0 + side, h)
        if (xs, ys, xe, ye) == (x0, y0, x0 + side, y0 + side):
            return self.region(xs, ys, xe, ye)
        out = np.zeros((side, side, *self.shape[2:]), np.uint8)
        if xe > xs and ye > ys:
            out[ys - y0:ye - y0, xs - x0:xe - x0] = self.region(xs, ys, xe, ye)
        return out

    def full(self) -> np.ndarray:
        """The mean over the whole frame (into the stage's preallocated buffer; read-only)."""
        if self._full is None:
            h, w = self.shape[:2]
            self._full = self.region(0, 0, w, h, out=self._full_out)
            self._full.setflags(write=False)
        return self._full


class RunningMean:
    """The mean of the last `frames` frames of one video stream (1 = the frame itself), applied by the detection
    stage (`towerkit.detect.stage`) before its backend sees the frame; `grey` = the backend reads grey."""

    def __init__(self, frames: int = 4, grey: bool = False) -> None:
        if not 1 <= int(frames) <= 64:
            raise DetectorError(f"temporal mean over {frames!r} frames: use 1 (off) to 64")
        self.frames = int(frames)
        self.grey = bool(grey)
        self._ring: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the past frames (a new clip, a camera move)."""
        self._count = 0
        self._next = 0

    def push(self, image: np.ndarray, latest: int | None = None) -> MeanFrame:
        """Add `image` (H x W x 3 BGR, or H x W grey when `grey`) and return the mean of the latest frames (at most
        `latest` of them: the stage asks for fewer when the aircraft moves fast, see `towerkit.detect.stage`)."""
        check_image(image, grey=self.grey)
        if self._ring is None or self._ring.shape[1:] != image.shape:
            self._ring = np.empty((self.frames, *image.shape), np.uint8)
            height, width = image.shape[:2]
            out_shape = (height, width) if self.grey or image.ndim == 2 else image.shape
            self._full_out = np.empty(out_shape, np.uint8)
            self.reset()
        elif self._full_out.flags.writeable is False:
            self._full_out = np.empty_like(self._full_out)  # the previous mean may still be read by a caller
        np.copyto(self._ring[self._next], image)
        newest = self._next
        self._next = (self._next + 1) % self.frames
        self._count = min(self._count + 1, self.frames)
        count = self._count if latest is None else max(1, min(int(latest), self._count))
        if count == self._count:
            return MeanFrame(self._ring, self._count, self.grey, self._full_out)
        index = tuple((newest - k) % self.frames for k in range(count))
        return MeanFrame(self._ring, count, self.grey, self._full_out, index)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """Fold `image` in and return the whole mean frame (uint8, a new array)."""
        return self.push(image).full().copy()
