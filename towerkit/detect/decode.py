"""Decode video straight to grey for backends that read grey (`DetectorInfo.accepts_grey`).

Why: OpenCV's decoder converts every frame from the codec's YUV to BGR; for a 1080p mp4v frame that conversion is
most of the decode (about 12 ms BGR against 3 ms raw on this project's machine), and a grey-reading backend then
converts BGR back to grey. The luma plane is the grey image already: `grey_source` asks OpenCV's FFmpeg backend
for the raw frame (`CAP_PROP_CONVERT_RGB` off), which for planar YUV is the Y plane, and maps it from video range
(16..235, every codec but motion JPEG) to full range with one lookup table, so it matches `cvtColor(BGR2GRAY)` of
the BGR decode within about 2 grey levels (on the synthetic and rendered clips: the codec's chroma drift). Sources
that are not an FFmpeg capture of a planar YUV stream (test doubles, other backends, RGB codecs) are left as they
are and their BGR frames go to the stage, which converts only the windows it reads.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["GreySource", "grey_source", "video_range_lut"]

#: Pixel formats (CAP_PROP_CODEC_PIXEL_FORMAT, as fourcc text) whose raw frame is a full-size Y plane first.
_PLANAR_YUV = {"I420", "IYUV", "YV12", "NV12", "NV21", "Y42B", "444P", "422P", "Y444"}
#: Codecs (CAP_PROP_FOURCC) whose luma is full range (JPEG's), not video range.
_FULL_RANGE_CODECS = {"MJPG", "mjpg", "jpeg", "JPEG"}


def video_range_lut() -> np.ndarray:
    """uint8 -> uint8: video-range luma (16..235) to full range (0..255), rounded and clipped."""
    return np.clip(np.round((np.arange(256) - 16.0) * 255.0 / 219.0), 0, 255).astype(np.uint8)


def _fourcc(value: float) -> str:
    code = int(value) & 0xFFFFFFFF
    return code.to_bytes(4, "little").decode("ascii", errors="replace")


class GreySource:
    """A cv2.VideoCapture read as grey frames (H x W uint8); `read()` / `release()` like the capture."""

    def __init__(self, capture: Any, full_range: bool, size: tuple[int, int]) -> None:
        self.capture = capture
        self._lut = None if full_range else video_range_lut()
        self._width, self._height = size

    def read(self) -> tuple[bool, Any]:
        ok, frame = self.capture.read()
        if not ok or frame is None:
            return ok, frame
        if frame.ndim == 3:  # height x width x 1 from some builds
            frame = frame[..., 0]
        if frame.shape != (self._height, self._width):  # the whole planar buffer: the Y plane comes first
            frame = frame.reshape(-1)[:self._height * self._width].reshape(self._height, self._width)
        if self._lut is not None:
            import cv2

            frame = cv2.LUT(frame, self._lut)
        return True, frame

    def get(self, prop: int) -> float:
        return self.capture.get(prop)

    def release(self) -> None:
        self.capture.release()


def grey_source(source: Any) -> Any:
    """`source` decoding to grey when it is an OpenCV FFmpeg capture of a planar YUV stream not read yet (a
    `GreySource`), else `source` itself (its frames stay BGR)."""
    import cv2

    if not isinstance(source, cv2.VideoCapture) or not source.isOpened():
        return source
    try:
        if source.getBackendName() != "FFMPEG" or source.get(cv2.CAP_PROP_POS_FRAMES) > 0:
            return source
        pixel_format = _fourcc(source.get(cv2.CAP_PROP_CODEC_PIXEL_FORMAT))
        width, height = (int(source.get(p)) for p in (cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT))
        if pixel_format not in _PLANAR_YUV or width <= 0 or height <= 0:
            return source
        if not source.set(cv2.CAP_PROP_CONVERT_RGB, 0):
            return source
    except cv2.error:
        return source
    _quiet_raw_format_warning()
    return GreySource(source, _fourcc(source.get(cv2.CAP_PROP_FOURCC)) in _FULL_RANGE_CODECS, (width, height))


def _quiet_raw_format_warning() -> None:
    """OpenCV's FFmpeg backend warns once per process on the first raw (unconverted) frame that it "will be treated
    as 8UC1": that is exactly the Y plane asked for, so its log level drops to errors (process-wide: OpenCV's log
    level has no per-capture setting) rather than print a misleading warning into every `towerkit run`."""
    import cv2

    if cv2.utils.logging.getLogLevel() > cv2.utils.logging.LOG_LEVEL_ERROR:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
