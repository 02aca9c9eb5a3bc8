"""Inputs of the runtime: camera video feeds read in step (a detections CSV is read by towerkit.runtime.replay).

Each video feed is decoded on its own reader thread into a small queue (OpenCV releases the GIL while decoding,
so two feeds decode in parallel with detection), and frame-sets are assembled in step: frame index k of every
live camera, at t_s = k / fps. A camera whose feed ends, stalls (no frame within `stall_timeout_s`) or raises is
dropped with a warning and the others go on; the run ends when no camera is left. A live feed that reconnects
(`towerkit.runtime.reconnect.ReconnectingSource`) is not dropped: while it reconnects or stalls the frame-sets go
on without it (`LiveStatus`), and each frame-set carries every camera's status.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from towerkit.errors import DataError
from towerkit.runtime.reconnect import LiveStatus

class FrameSource(Protocol):
    """What a reader thread needs: `read() -> (ok, frame)` like cv2.VideoCapture, and `release()`."""

    def read(self) -> tuple[bool, Any]: ...

    def release(self) -> None: ...


def is_stream_url(path: str) -> bool:
    return "://" in path


def open_video(path: str | Path) -> Any:
    """A cv2.VideoCapture for a file or stream URL; DataError when OpenCV cannot open it."""
    import cv2

    text = str(path)
    if not is_stream_url(text) and not Path(text).is_file():
        raise DataError(f"video {text}: no such file")
    capture = cv2.VideoCapture(text)
    if not capture.isOpened():
        raise DataError(f"video {text}: OpenCV cannot open it (unsupported codec or not a video)")
    return capture


def video_properties(capture: Any) -> tuple[float, int]:
    """(fps, frame count) a capture reports; 0 where unknown (live streams)."""
    import cv2

    fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    return (fps if np.isfinite(fps) else 0.0), max(count, 0)


_END = object()


@dataclass
class _Failure:
    error: BaseException


class ThreadedFeed:
    """One camera's frames, decoded ahead on a daemon thread into a queue of at most `buffer` frames."""

    def __init__(self, camera_id: str, source: FrameSource, buffer: int = 4) -> None:
        self.camera_id = camera_id
        self.source = self._source = source
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=max(buffer, 1))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"feed-{camera_id}", daemon=True)
        self._thread.start()

    def _put(self, item: Any) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                ok, frame = self._source.read()
                if not ok or frame is None:
                    self._put(_END)
                    return
                if not self._put(frame):
                    return
        except BaseException as exc:  # noqa: BLE001 - reported to the consumer, which drops the camera
            self._put(_Failure(exc))
        finally:
            try:
                self._source.release()
            except Exception:  # noqa: BLE001 - nothing useful to do with a failing release
                pass

    def buffered(self) -> int:
        """Frames decoded and waiting in the queue."""
        return self._queue.qsize()

    def next(self, timeout_s: float) -> tuple[str, Any]:
        """("frame", array) | ("end", None) | ("error", exception) | ("stall", None) after `timeout_s`."""
        try:
            item = self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return "stall", None
        if item is _END:
            return "end", None
        if isinstance(item, _Failure):
            return "error", item.error
        return "frame", item

    def close(self, join_timeout_s: float = 5.0) -> None:
        """Stop the reader and wait for it: a daemon thread still inside the decoder when the interpreter exits
        makes the C++ runtime abort the process ("terminate called without an active exception")."""
        self._stop.set()
        stop = getattr(self._source, "stop", None)
        if stop is not None:  # a reconnecting source waiting between attempts
            stop()
        try:  # unblock a reader waiting on a full queue
            while True:
                self._queue.get_nowait()
        except queue.Empty:
            pass
        if self._thread is not threading.current_thread():
            self._thread.join(join_timeout_s)


@dataclass(frozen=True)
class FrameSet:
    """Frame `frame_index` of every camera still live (`images`), taken at `t_s`; `ready_s` = perf_counter when complete."""

    frame_index: int
    t_s: float
    images: dict[str, np.ndarray]
    ready_s: float
    wait_s: float = 0.0
    #: camera id -> connected | reconnecting | stalled (towerkit.runtime.reconnect), for every camera still read.
    status: dict[str, str] = field(default_factory=dict)


@dataclass
class FeedSet:
    """Feeds read in step; cameras drop out (with a `notify` message) when their feed ends, stalls or errors."""

    feeds: dict[str, ThreadedFeed]
    fps: float
    sizes: Mapping[str, tuple[int, int]]
    stall_timeout_s: float = 5.0
    first_frame_timeout_s: float = 30.0
    notify: Callable[[str], None] = print
    dropped: dict[str, str] = field(default_factory=dict)
    live: LiveStatus | None = None

    def __post_init__(self) -> None:
        if self.live is None:
            self.live = LiveStatus(self.notify)

    def drop(self, camera_id: str, frame_index: int, reason: str) -> None:
        """Stop reading `camera_id` (its feed ended, stalled or errored, or its detector failed) and say so."""
        if camera_id not in self.feeds:
            return
        self.feeds.pop(camera_id).close(join_timeout_s=0.5)  # a stalled reader may never return: don't wait on it
        self.dropped[camera_id] = f"frame {frame_index}: {reason}"
        self.notify(f"camera {camera_id} dropped at frame {frame_index}: {reason}; continuing with "
                    f"{', '.join(sorted(self.feeds)) or 'no camera'}")

    def __iter__(self) -> Iterator[FrameSet]:
        frame_index = 0
        try:
            while self.feeds:
                started = time.perf_counter()
                timeout = self.first_frame_timeout_s if frame_index == 0 else self.stall_timeout_s
                live = self.live
                results = {c: live.next(c, self.feeds[c], timeout) for c in sorted(self.feeds)}
                if all(kind == "end" for kind, _ in results.values()):
                    self.close()  # every feed ended together: the normal end of a clip, nothing to warn about
                    self.feeds.clear()
                    return
                images: dict[str, np.ndarray] = {}
                for camera_id, (kind, item) in results.items():
                    if kind == "frame":
                        problem = _shape_problem(item, self.sizes[camera_id])
                        if problem is None:
                            images[camera_id] = item
                            live.got_frame(camera_id, self.feeds[camera_id])
                            continue
                        if frame_index == 0:
                            raise DataError(f"camera {camera_id}: {problem}")
                        self.drop(camera_id, frame_index, problem)
                    elif kind == "end":
                        self.drop(camera_id, frame_index, "feed ended")
                    elif kind == "stall":
                        if not live.stalled(camera_id, self.feeds[camera_id], timeout):
                            self.drop(camera_id, frame_index, f"no frame for {timeout:g} s (feed stalled)")
                    else:
                        self.drop(camera_id, frame_index, f"feed error: {type(item).__name__}: {item}")
                if not images:
                    if live.waiting(self.feeds):  # live cameras may come back: wait for them, write nothing
                        time.sleep(min(1.0 / self.fps, 0.1))
                        continue
                    return
                ready = time.perf_counter()
                status = {c: live.status.get(c, "connected") for c in sorted(self.feeds)}
                yield FrameSet(frame_index, frame_index / self.fps, images, ready, ready - started, status)
                frame_index += 1
        finally:
            self.close()

    def close(self) -> None:
        for feed in self.feeds.values():
            feed.close()


def _shape_problem(image: Any, size: tuple[int, int]) -> str | None:
    colour = isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3
    grey = isinstance(image, np.ndarray) and image.ndim == 2  # decoded to grey (towerkit.detect.decode)
    if not (colour or grey) or image.dtype != np.uint8:
        return f"frames must be H x W x 3 uint8 (got {getattr(image, 'shape', type(image).__name__)})"
    width, height = size
    if image.shape[:2] != (height, width):
        return (f"frames are {image.shape[1]}x{image.shape[0]} px but the camera descriptor says {width}x{height}; "
                "feed the camera's full-resolution video")
    return None
