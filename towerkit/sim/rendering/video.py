"""Video files written atomically (a temporary name in the same folder, renamed when complete) and probed back.

A reader never sees a half-written clip: an interrupted render leaves no `<camera_id>.mp4` at all.

Formats (all write and read back with this OpenCV build):
- "mp4v": MPEG-4 Part 2 in .mp4, plays in any standard player. OpenCV's FFmpeg writer pins the quantiser at >= 3,
  which erases ~1 level sensor noise and most of a 10 NM target's ~10 level contrast (measured: 1080p sky noise
  1.35 -> 0.13 levels; target dip -9.6 -> -1.8 levels); ~1.4 MB per 10 s at 1080p.
- "mjpg": OpenCV's own Motion-JPEG encoder in .avi, every frame intra-coded: keeps ~85 % of such a target's
  contrast and the noise texture; ~64 MB per 10 s at 1080p. The format for tuning detectors on faint targets.
- "ffv1": FFV1 in .mkv, lossless; ~70 MB per second at 1080p and slow (~9 frames/s to encode).
"""

from __future__ import annotations

import os
import uuid
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np

from towerkit.errors import DataError



@dataclass(frozen=True)
class VideoFormat:
    """A codec, its container suffix and the OpenCV backend that writes it."""

    fourcc: str
    suffix: str
    backend: str  # "ffmpeg" or "opencv_mjpeg"


VIDEO_FORMATS: dict[str, VideoFormat] = {
    "mp4v": VideoFormat("mp4v", ".mp4", "ffmpeg"),
    "mjpg": VideoFormat("MJPG", ".avi", "opencv_mjpeg"),
    "ffv1": VideoFormat("FFV1", ".mkv", "ffmpeg"),
}


def video_format(name: str) -> VideoFormat:
    """The VideoFormat called `name`; DataError naming the known ones otherwise."""
    if name not in VIDEO_FORMATS:
        raise DataError(f"unknown video format {name!r} (known: {', '.join(VIDEO_FORMATS)})")
    return VIDEO_FORMATS[name]


@dataclass(frozen=True)
class VideoInfo:
    """What cv2.VideoCapture reports about a file (frame count by decoding every frame, not the header)."""

    frames: int
    width_px: int
    height_px: int
    fps: float


class AtomicVideoWriter:
    """cv2.VideoWriter into `<dir>/.<name>.<random>.tmp<suffix>`, renamed onto `path` by `close()` (context manager).

    Frames are BGR uint8 (OpenCV's order) of exactly `size_px` = (width, height). `path` must end with the
    format's suffix (.mp4 for "mp4v"), since FFmpeg picks the container from it.
    """

    def __init__(self, path: Path, fps: float, size_px: tuple[int, int], format_name: str = "mp4v") -> None:
        import cv2

        fmt = video_format(format_name)
        self.path = Path(path)
        if self.path.suffix != fmt.suffix:
            raise DataError(f"{self.path}: a {format_name!r} video must be named *{fmt.suffix}")
        self.size_px = (int(size_px[0]), int(size_px[1]))
        self.temp_path = self.path.with_name(f".{self.path.stem}.{uuid.uuid4().hex[:8]}.tmp{self.path.suffix}")
        self.frames = 0
        backend = cv2.CAP_OPENCV_MJPEG if fmt.backend == "opencv_mjpeg" else cv2.CAP_FFMPEG
        self._writer = cv2.VideoWriter(
            str(self.temp_path), backend, cv2.VideoWriter_fourcc(*fmt.fourcc), float(fps), self.size_px
        )
        if not self._writer.isOpened():
            self._writer.release()
            self.temp_path.unlink(missing_ok=True)
            raise DataError(
                f"{self.path}: OpenCV cannot open a {format_name!r} video writer for {self.size_px[0]}x"
                f"{self.size_px[1]} at {fps} fps (this OpenCV build lacks the codec; try video format 'mp4v')"
            )

    def write(self, image_bgr: np.ndarray) -> None:
        height, width = image_bgr.shape[:2]
        if (width, height) != self.size_px or image_bgr.dtype != np.uint8 or image_bgr.ndim != 3:
            raise DataError(
                f"{self.path}: frame {self.frames} is {width}x{height} {image_bgr.dtype} with shape {image_bgr.shape}; "
                f"the video is {self.size_px[0]}x{self.size_px[1]} uint8 BGR"
            )
        self._writer.write(image_bgr)
        self.frames += 1

    def close(self) -> Path:
        """Finish the file and move it into place; returns the final path."""
        self._writer.release()
        os.replace(self.temp_path, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        self._writer.release()
        self.temp_path.unlink(missing_ok=True)

    def __enter__(self) -> "AtomicVideoWriter":
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


def probe_video(path: Path) -> VideoInfo:
    """Open a video with cv2.VideoCapture and count its frames by reading them (DataError if it does not open)."""
    import cv2

    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            raise DataError(f"{path}: OpenCV cannot open this video (missing file or unsupported codec)")
        fps = float(capture.get(cv2.CAP_PROP_FPS))
        frames, width, height = 0, 0, 0
        while True:
            ok, image = capture.read()
            if not ok:
                break
            frames += 1
            height, width = image.shape[:2]
        return VideoInfo(frames=frames, width_px=width, height_px=height, fps=fps)
    finally:
        capture.release()
