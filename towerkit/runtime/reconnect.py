"""Live camera feeds that come back: a source that reopens its stream with backoff, and each camera's status.

Why: a tower camera's stream drops (network, encoder restart, a recording rotated) and comes back; a runtime
that drops the camera for good after the first hiccup needs a person to restart it. `ReconnectingSource` is a
`FrameSource` (read()/release()) that never reports the end of its feed while it may still come back: when a
read fails (or the stream ends, or opening fails) it releases the capture and reopens it after a delay that
grows from `initial_s` by `factor` up to `max_s`, reset by the next frame; after `give_up_s` without a frame
(None: never) it reports the end and the camera is dropped as before.

`LiveStatus` is what the frame-set assembler (`towerkit.runtime.feeds.FeedSet`) asks about such sources: a
camera is `connected` (frames arriving), `reconnecting` (its source is reopening: the frame-sets go on without
it, nobody waits for it) or `stalled` (connected, but no frame for the stall timeout: kept, not waited for until
its next frame). Each change is said once on stderr (`notify`) and every row carries the statuses
(`camera_status`). Messages name the camera and its redacted address only (`towerkit.runtime.site.redact`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["LiveStatus", "ReconnectConfig", "ReconnectingSource", "open_capture"]

STATUSES = ("connected", "reconnecting", "stalled")


class ReconnectConfig(BaseModel):
    """How a live feed is reopened (the site file's `reconnect:` section)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    initial_s: Annotated[float, Field(gt=0, le=600)] = 0.5
    max_s: Annotated[float, Field(gt=0, le=3600)] = 30.0
    factor: Annotated[float, Field(ge=1, le=10)] = 2.0
    #: Drop the camera after this long without a frame (None: keep trying for as long as the run lasts).
    give_up_s: Annotated[float, Field(gt=0)] | None = None
    #: OpenCV's open and read timeouts for stream URLs: a hung connection fails instead of blocking the reader.
    open_timeout_s: Annotated[float, Field(gt=0, le=600)] = 10.0
    read_timeout_s: Annotated[float, Field(gt=0, le=600)] = 5.0

    def delays(self) -> "Backoff":
        return Backoff(self.initial_s, self.max_s, self.factor)


class Backoff:
    """initial_s, initial_s * factor, ... capped at max_s; `reset()` after a success."""

    def __init__(self, initial_s: float, max_s: float, factor: float) -> None:
        self.initial_s, self.max_s, self.factor = initial_s, max(max_s, initial_s), factor
        self._next = initial_s

    def next(self) -> float:
        delay, self._next = self._next, min(self._next * self.factor, self.max_s)
        return delay

    def reset(self) -> None:
        self._next = self.initial_s


def open_capture(url: str, config: ReconnectConfig) -> Any | None:
    """A cv2.VideoCapture of `url` (a stream URL, with OpenCV's open/read timeouts, or a file path), or None when
    it cannot be opened. Never raises with the URL in the message."""
    import cv2

    if "://" in url:
        capture = cv2.VideoCapture(url, cv2.CAP_FFMPEG, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(config.open_timeout_s * 1000),
                                                         cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(config.read_timeout_s * 1000)])
    else:
        capture = cv2.VideoCapture(url)
    if capture.isOpened():
        return capture
    capture.release()
    return None


class ReconnectingSource:
    """One camera's live feed, reopened with backoff whenever it drops (see the module docstring)."""

    def __init__(self, camera_id: str, url: str, display: str, config: ReconnectConfig = ReconnectConfig(),
                 notify: Callable[[str], None] = print, scrub: Callable[[str], str] = lambda text: text,
                 opener: Callable[[str, ReconnectConfig], Any | None] = open_capture) -> None:
        self.camera_id, self.display = camera_id, display
        self._url, self._config, self._notify, self._scrub, self._opener = url, config, notify, scrub, opener
        self._backoff = config.delays()
        self._capture: Any | None = None
        self._stop = threading.Event()
        self._last_frame_at = time.monotonic()
        #: True while the feed is being reopened after a failed open or a loss (read by LiveStatus from the
        #: consumer's thread); False while connecting the first time and while frames arrive.
        self.reconnecting = False
        self.reconnects = 0

    def read(self) -> tuple[bool, Any]:
        """The next frame; blocks while reconnecting; (False, None) only when stopped or given up."""
        while not self._stop.is_set():
            if self._capture is None and not self._open():
                continue
            try:
                ok, frame = self._capture.read()
            except Exception as exc:  # noqa: BLE001 - a failing decoder is a dropped feed like any other
                ok, frame, reason = False, None, f"read failed ({self._scrub(f'{type(exc).__name__}: {exc}')})"
            else:
                reason = "the stream ended or a read failed"
            if ok and frame is not None:
                self.reconnecting = False
                self._backoff.reset()
                self._last_frame_at = time.monotonic()
                return True, frame
            self._lost(reason)
        return False, None

    def _lost(self, reason: str) -> None:
        self._release_capture()
        self.reconnecting = True
        self.reconnects += 1
        self._notify(f"camera {self.camera_id}: feed {self.display} lost ({reason}); reconnecting")

    def _open(self) -> bool:
        """Try to open the feed once; on failure wait the next backoff delay. False when not open."""
        given_up = self._config.give_up_s is not None and time.monotonic() - self._last_frame_at > self._config.give_up_s
        if given_up:
            self._notify(f"camera {self.camera_id}: no frame from {self.display} for {self._config.give_up_s:g} s; "
                         "giving up on it")
            self._stop.set()
            return False
        try:
            capture = self._opener(self._url, self._config)
        except Exception as exc:  # noqa: BLE001 - reported (scrubbed) and retried
            capture, detail = None, self._scrub(f"{type(exc).__name__}: {exc}")
        else:
            detail = "cannot be opened"
        if capture is not None:
            self._capture = capture
            return True
        self.reconnecting = True
        delay = self._backoff.next()
        self._notify(f"camera {self.camera_id}: feed {self.display} {detail}; next try in {delay:g} s")
        self._stop.wait(delay)
        return False

    def _release_capture(self) -> None:
        capture, self._capture = self._capture, None
        if capture is not None:
            try:
                capture.release()
            except Exception:  # noqa: BLE001 - nothing useful to do with a failing release
                pass

    def stop(self) -> None:
        """Wake a reader waiting between attempts (ThreadedFeed.close calls it)."""
        self._stop.set()

    def release(self) -> None:
        self._stop.set()
        self._release_capture()


class LiveStatus:
    """Each camera's status for FeedSet (see the module docstring); only sources with `reconnecting` take part."""

    def __init__(self, notify: Callable[[str], None] = print) -> None:
        self.notify = notify
        self.status: dict[str, str] = {}

    @staticmethod
    def is_live(source: Any) -> bool:
        return hasattr(source, "reconnecting")

    def _set(self, camera_id: str, status: str, why: str = "") -> None:
        if self.status.get(camera_id) != status:
            self.status[camera_id] = status
            self.notify(f"camera {camera_id}: {status}{why}")

    def next(self, camera_id: str, feed: Any, timeout_s: float) -> tuple[str, Any]:
        """`feed.next` for FeedSet: a live camera is waited for in short slices, so one that starts reconnecting
        while the others have their frame (a failed first connection, a drop) stops holding the frame-set up."""
        wait = self.wait_s(camera_id, feed, timeout_s)
        if wait <= 0.0 or not self.is_live(feed.source):
            return feed.next(wait)
        deadline = time.perf_counter() + wait
        while True:
            left = deadline - time.perf_counter()
            kind, item = feed.next(max(min(0.05, left), 0.0))
            if kind != "stall" or left <= 0.05 or (feed.source.reconnecting and feed.buffered() == 0):
                if kind == "stall" and feed.source.reconnecting:
                    self._set(camera_id, "reconnecting")
                return kind, item

    def wait_s(self, camera_id: str, feed: Any, timeout_s: float) -> float:
        """How long to wait for this camera's next frame (`feed`: a ThreadedFeed): not at all while its source
        reconnects with nothing left in its buffer, or while it is stalled."""
        if not self.is_live(feed.source):
            return timeout_s
        if feed.source.reconnecting and feed.buffered() == 0:
            self._set(camera_id, "reconnecting")
            return 0.0
        return 0.0 if self.status.get(camera_id) == "stalled" else timeout_s

    def got_frame(self, camera_id: str, feed: Any) -> None:
        if self.is_live(feed.source):
            self._set(camera_id, "connected")

    def stalled(self, camera_id: str, feed: Any, timeout_s: float) -> bool:
        """A live camera without a frame in time is kept (True) and marked stalled (unless it is reconnecting)."""
        if not self.is_live(feed.source):
            return False
        if timeout_s > 0 and not feed.source.reconnecting and self.status.get(camera_id) != "stalled":
            self._set(camera_id, "stalled", f" (no frame for {timeout_s:g} s)")
        return True

    def waiting(self, feeds: Mapping[str, Any]) -> bool:
        """Whether any camera may still deliver (a live one): the assembler waits instead of ending the run."""
        return any(self.is_live(f.source) for f in feeds.values())

    def summary(self, camera_ids: list[str]) -> str:
        """`id=status;...` for the row's `camera_status` column (live cameras only)."""
        return ";".join(f"{c}={self.status[c]}" for c in camera_ids if c in self.status)
