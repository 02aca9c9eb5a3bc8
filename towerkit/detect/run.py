"""Run a detector over a video file and write the detections CSV (`towerkit detect`).

The frame loop is here, not in the CLI, so scripts and the runtime get the same behaviour: frames are read with
OpenCV, `t_s = frame / fps`, and the detector is wrapped as its `info` asks (tiled for backends that want 640-px
tiles) or as `mode` says:
- "direct": the backend sees whole frames;
- "tiled":  `TiledDetector` (paper's six tiles + second pass) on every frame;
- "roi":    `RoiTracker` over `TiledDetector`: full tiling to acquire, then ROI tiles around the predictions;
- "auto":   "tiled" if the backend's info says wants_tiling, else "direct".
Any mode can detect on the running mean of the last N frames (`temporal_frames`, see `towerkit.detect.temporal`);
by default the N the backend's info asks for (`DetectorInfo.temporal_frames`: 6 for `contrast`), as the runtime does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from towerkit.detect.detections import Detections
from towerkit.detect.io import detections_frame, write_csv_atomic
from towerkit.detect.protocol import Detector
from towerkit.detect.registry import create_detector
from towerkit.detect.roi import RoiTracker
from towerkit.detect.temporal import TemporalMean
from towerkit.detect.tiling import TiledDetector, TilingConfig
from towerkit.errors import DataError, DetectorError

__all__ = ["DetectRun", "Mode", "backend_temporal_frames", "detect_video", "wrap_detector"]

Mode = Literal["auto", "direct", "tiled", "roi"]
Progress = Callable[[int, int], None]  # (frames done, frames in the video or 0 when unknown)


@dataclass(frozen=True)
class DetectRun:
    """What one `detect_video` call did."""

    video: Path
    out: Path
    camera_id: str
    detector: str
    mode: str
    frames: int
    boxes: int
    frames_with_boxes: int
    seconds: float

    @property
    def ms_per_frame(self) -> float:
        return 1000.0 * self.seconds / max(self.frames, 1)


def wrap_detector(detector: Detector, mode: Mode, tiling: TilingConfig | None = None,
                  temporal_frames: int | None = None) -> tuple[Detector, str]:
    """`detector` wrapped for `mode` (and, with temporal_frames > 1, fed the mean of that many frames; None: the
    number its info asks for), and the mode actually used ("auto" resolved)."""
    temporal_frames = backend_temporal_frames(detector, temporal_frames)
    if mode == "auto":
        mode = "tiled" if detector.info.wants_tiling else "direct"
    if mode == "direct":
        wrapped: Detector = detector
    elif mode == "tiled":
        wrapped = TiledDetector(detector, tiling)
    elif mode == "roi":
        wrapped = RoiTracker(TiledDetector(detector, tiling))
    else:
        raise DetectorError(f"unknown detection mode {mode!r}; use auto, direct, tiled or roi")
    if temporal_frames > 1:
        return TemporalMean(wrapped, temporal_frames), f"{mode}, mean of {temporal_frames} frames"
    return wrapped, mode


def backend_temporal_frames(detector: Detector, requested: int | None) -> int:
    """The running-mean length to feed `detector`: `requested`, or when None what its info asks for (1 if its
    info says nothing, as a plugin's may not)."""
    if requested is not None:
        return int(requested)
    return int(getattr(getattr(detector, "info", None), "temporal_frames", 1) or 1)


def detect_video(video: Path, camera_id: str, detector_name: str, settings: dict[str, Any], out: Path,
                 mode: Mode = "auto", tiling: TilingConfig | None = None, max_frames: int | None = None,
                 progress: Progress | None = None, temporal_frames: int | None = None) -> DetectRun:
    """Detect aircraft in every frame of `video` (one camera) and write the detections CSV to `out`;
    `temporal_frames` > 1 detects on the running mean of that many frames (`towerkit.detect.temporal`; None:
    the backend's own choice)."""
    import cv2

    video = Path(video)
    if not video.is_file():
        raise DataError(f"video {video} does not exist")
    detector, used = wrap_detector(create_detector(detector_name, **settings), mode, tiling, temporal_frames)
    capture = cv2.VideoCapture(str(video))
    if not capture.isOpened():
        raise DataError(f"{video}: OpenCV cannot open it as a video (is it an .mp4/.avi file?)")
    fps = capture.get(cv2.CAP_PROP_FPS) or 0.0
    if not fps > 0:
        capture.release()
        raise DataError(f"{video}: the video states no frame rate; re-encode it with one")
    total = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    if max_frames is not None:
        total = min(total, max_frames) if total else max_frames
    rows: list[tuple[int, float, str, Detections]] = []
    index, busy = 0, 0.0
    try:
        while max_frames is None or index < max_frames:
            ok, frame = capture.read()
            if not ok:
                break
            start = time.perf_counter()
            dets = detector(frame)
            busy += time.perf_counter() - start
            rows.append((index, index / fps, camera_id, dets))
            index += 1
            if progress is not None:
                progress(index, total)
    finally:
        capture.release()
    if index == 0:
        raise DataError(f"{video}: no frame could be read")
    table = detections_frame(rows)
    write_csv_atomic(table, Path(out))
    return DetectRun(video=video, out=Path(out), camera_id=camera_id, detector=detector_name, mode=used,
                     frames=index, boxes=len(table), frames_with_boxes=sum(1 for r in rows if len(r[3])),
                     seconds=busy)
