"""Run the detection stage over a video file and write the detections CSV (`towerkit detect`).

The frame loop is here, not in the CLI, so scripts get the same behaviour: frames are read with OpenCV,
`t_s = frame / fps`, and each frame goes through the one detection stage (`towerkit.detect.stage`) built from a
`DetectorSpec`, exactly as the runtime runs a bundle's: the running mean the backend asks for (6 frames for
`contrast`; `temporal_frames` overrides it), the mode ("auto": tiled for backends that want 640-px tiles, else
direct; "roi": tiles to acquire, then a small tile around the aircraft), and the choice of the aircraft's box.
Frames are decoded to grey when the backend reads grey (`towerkit.detect.decode`), as the runtime decodes them.
Every detection goes into the CSV; the chosen boxes (what the runtime positions) optionally into a second one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from towerkit.detect.decode import grey_source
from towerkit.detect.detections import Detections
from towerkit.detect.io import detections_frame, write_csv_atomic
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.stage import detection_stage
from towerkit.errors import DataError

__all__ = ["DetectRun", "detect_video"]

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


def detect_video(video: Path, camera_id: str, spec: DetectorSpec, out: Path, max_frames: int | None = None,
                 progress: Progress | None = None, chosen_out: Path | None = None) -> DetectRun:
    """Detect aircraft in every frame of `video` (one camera, `spec` with that camera's settings) and write the
    detections CSV to `out`; with `chosen_out`, also the box the stage chose as the aircraft in each frame (the
    same columns, at most one row per frame)."""
    import cv2

    video = Path(video)
    if not video.is_file():
        raise DataError(f"video {video} does not exist")
    stage = detection_stage(spec, camera_id)
    capture = cv2.VideoCapture(str(video))
    if not capture.isOpened():
        raise DataError(f"{video}: OpenCV cannot open it as a video (is it an .mp4/.avi file?)")
    fps = capture.get(cv2.CAP_PROP_FPS) or 0.0
    if not fps > 0:
        capture.release()
        raise DataError(f"{video}: the video states no frame rate; re-encode it with one")
    total = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    if stage.accepts_grey:  # the same decode as the runtime's: luma for a backend that reads grey
        capture = grey_source(capture)
    if max_frames is not None:
        total = min(total, max_frames) if total else max_frames
    rows: list[tuple[int, float, str, Detections]] = []
    chosen: list[tuple[int, float, str, Detections]] = []
    index, busy = 0, 0.0
    try:
        while max_frames is None or index < max_frames:
            ok, frame = capture.read()
            if not ok:
                break
            start = time.perf_counter()
            result = stage(frame)
            busy += time.perf_counter() - start
            rows.append((index, index / fps, camera_id, result.detections))
            if result.chosen is not None:
                chosen.append((index, index / fps, camera_id, result.detections.filter([result.chosen])))
            index += 1
            if progress is not None:
                progress(index, total)
    finally:
        capture.release()
    if index == 0:
        raise DataError(f"{video}: no frame could be read")
    table = detections_frame(rows)
    write_csv_atomic(table, Path(out))
    if chosen_out is not None:
        write_csv_atomic(detections_frame(chosen), Path(chosen_out))
    return DetectRun(video=video, out=Path(out), camera_id=camera_id, detector=spec.backend, mode=stage.description,
                     frames=index, boxes=len(table), frames_with_boxes=sum(1 for r in rows if len(r[3])),
                     seconds=busy)
