"""Fault containment for detector backends: a backend can raise, return garbage or hang without taking the run down.

Why: a backend is third-party code (an entry-point plugin) running on live video for hours. One exception, one
NaN box or one call that never returns must cost that camera a frame, not the run. Two parts:

- `GuardedBackend` wraps any backend callable before it goes into the detection stage (tiling, ROI; a backend's
  `detect_batch` stays available, so an ONNX backend still gets all tiles of a frame in one call). Each call runs
  on the guard's own daemon worker thread under a deadline; a call that overruns it is abandoned (the worker
  is left behind, a fresh one serves the next call) and raised as `BackendStalled`. What comes back is checked:
  it must be a `Detections`; boxes that are not finite, not inside the image, not of positive size or not numeric
  are discarded and counted (`rejected_boxes`), the rest are used.
- `CameraHealth` decides what a failure means for the camera: it is dropped ("down") only after `max_failures`
  failed frames in a row, then retried after a backoff that doubles each failed retry (`backoff_s` ..
  `max_backoff_s`), and it is back ("up") at its first good frame.

A backend stuck in C code that holds the GIL cannot be abandoned by any thread; backends that release it (numpy,
OpenCV, onnxruntime, sleep) or run Python code can.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from towerkit.detect.detections import Detections, centres_inside
from towerkit.errors import DetectorError


_POLL_S = 0.05


class BackendFault(DetectorError):
    """One call of a backend failed (raised, returned something that is not Detections)."""


class BackendStalled(BackendFault):
    """One call of a backend did not return within its deadline; the call was abandoned."""


@dataclass
class _Call:
    fn: Callable[[Any], Any]
    frame: Any  # one image, or a list of them for `detect_batch`
    done: threading.Event
    result: Any = None
    error: BaseException | None = None


class _Worker:
    """A daemon thread running backend calls one at a time; abandoned (never joined) when a call hangs."""

    def __init__(self, backend: Callable[[np.ndarray], Any], name: str) -> None:
        self.backend = backend
        self.calls: queue.SimpleQueue[_Call | None] = queue.SimpleQueue()
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while True:
            call = self.calls.get()
            if call is None:
                return
            try:
                call.result = call.fn(call.frame)
            except BaseException as exc:  # noqa: BLE001 - SystemExit/KeyboardInterrupt of a plugin too
                call.error = exc
            call.done.set()

    def stop(self) -> None:
        self.calls.put(None)


def valid_boxes(found: Any, width_px: int, height_px: int) -> tuple[Detections, int]:
    """(the usable boxes of a backend's result, how many were discarded). The result must be `Detections`
    (BackendFault otherwise); a box is usable when numeric, finite, of positive size and with its centre inside
    the image (pixel centres 0 .. size - 1, half a pixel of slack)."""
    if not isinstance(found, Detections):
        raise BackendFault(f"backend returned {type(found).__name__}, not Detections")
    try:
        boxes = np.asarray(found.xywh, dtype=np.float64).reshape(-1, 4)
        scores = np.asarray(found.score, dtype=np.float64).reshape(-1)
        classes = np.asarray(found.class_id).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise BackendFault(f"backend returned Detections with non-numeric arrays ({exc})") from None
    if len(scores) != len(boxes) or len(classes) != len(boxes):
        raise BackendFault(f"backend returned {len(boxes)} boxes with {len(scores)} scores, {len(classes)} classes")
    with np.errstate(invalid="ignore"):
        keep = (np.isfinite(boxes).all(axis=1) & np.isfinite(scores) & (boxes[:, 2] > 0) & (boxes[:, 3] > 0)
                & centres_inside(boxes, width_px, height_px)
                & (boxes[:, 2] <= 2.0 * width_px) & (boxes[:, 3] <= 2.0 * height_px))
    rejected = int(len(boxes) - keep.sum())
    if rejected == 0:
        return found, 0
    return Detections(boxes[keep], scores[keep], classes[keep]), rejected


class GuardedBackend:
    """A backend callable under a per-call deadline with its results checked; keeps the backend's `info`."""

    def __init__(self, backend: Callable[[np.ndarray], Any], deadline_s: float, name: str = "backend",
                 first_deadline_s: float | None = None) -> None:
        self.backend = backend
        self.info = getattr(backend, "info", None)
        self.deadline_s = float(deadline_s)
        #: The first call may load models or compile kernels: it gets this longer deadline.
        self.first_deadline_s = float(first_deadline_s if first_deadline_s is not None else deadline_s)
        self.name = name
        self.rejected_boxes = 0
        self.stalled_calls = 0
        self._calls = 0
        self._closed = threading.Event()
        self._worker = _Worker(backend, f"detector-{name}")
        batch = getattr(backend, "detect_batch", None)
        if callable(batch):  # tiling hands a batching backend all tiles of a frame in one call: keep that
            self._batch = batch
            self.detect_batch = self._detect_batch

    def __call__(self, frame: np.ndarray) -> Detections:
        found, rejected = valid_boxes(self._run(self.backend, frame), *_size(frame))
        self.rejected_boxes += rejected
        return found

    def _detect_batch(self, frames: list[np.ndarray]) -> list[Detections]:
        """The backend's `detect_batch` under the same deadline and checks (each image's result on its own)."""
        results = self._run(self._batch, list(frames))
        if not isinstance(results, (list, tuple)) or len(results) != len(frames):
            raise BackendFault(f"backend's detect_batch returned {type(results).__name__} for {len(frames)} images, "
                               "not one Detections per image")
        out = []
        for frame, result in zip(frames, results):
            found, rejected = valid_boxes(result, *_size(frame))
            self.rejected_boxes += rejected
            out.append(found)
        return out

    def _run(self, fn: Callable[[Any], Any], frame: Any) -> Any:
        deadline = self.first_deadline_s if self._calls == 0 else self.deadline_s
        self._calls += 1
        call = _Call(fn, frame, threading.Event())
        self._worker.calls.put(call)
        ends = time.monotonic() + deadline
        while not call.done.wait(max(0.0, min(_POLL_S, ends - time.monotonic()))):  # in slices: `close` frees
            if self._closed.is_set():  # a caller waiting here when the run stops
                raise BackendStalled("the run stopped while the backend was running")
            if time.monotonic() < ends:
                continue
            self.stalled_calls += 1
            self._worker.stop()  # ends the old worker if the hung call ever returns
            self._worker = _Worker(self.backend, f"detector-{self.name}")
            raise BackendStalled(f"no result within {deadline:g} s (backend hung; call abandoned)")
        if call.error is not None:
            error = call.error
            raise BackendFault(f"backend raised {type(error).__name__}: {_short(error)}") from error
        return call.result

    def close(self) -> None:
        """Stop the worker and free any caller still waiting on it (the run is ending)."""
        self._closed.set()
        self._worker.stop()


def _size(frame: np.ndarray) -> tuple[int, int]:
    height, width = frame.shape[:2]
    return width, height


def _short(error: BaseException, limit: int = 200) -> str:
    text = " ".join(str(error).split())
    return text if len(text) <= limit else text[:limit] + "..."


@dataclass
class CameraHealth:
    """Failure bookkeeping of one camera, in stream time (`t_s` of the frame-sets)."""

    max_failures: int = 3
    backoff_s: float = 1.0
    max_backoff_s: float = 60.0
    failures_in_row: int = 0
    failures_total: int = 0
    down: bool = False
    retry_at_s: float = 0.0
    _next_backoff_s: float = 0.0
    last_reason: str = ""

    def should_run(self, t_s: float) -> bool:
        """Whether to run the detector on this frame-set (always while up; once per backoff while down)."""
        return not self.down or t_s >= self.retry_at_s

    def succeeded(self) -> bool:
        """Record a good frame; True when this brought a down camera back."""
        recovered = self.down
        self.failures_in_row, self.down, self._next_backoff_s = 0, False, 0.0
        return recovered

    def failed(self, t_s: float, reason: str) -> bool:
        """Record a failed frame; True when this took the camera down (or a retry failed: it stays down)."""
        self.failures_in_row += 1
        self.failures_total += 1
        self.last_reason = reason
        if not self.down and self.failures_in_row < self.max_failures:
            return False
        self._next_backoff_s = min(self.max_backoff_s, self._next_backoff_s * 2 if self._next_backoff_s else self.backoff_s)
        self.retry_at_s = t_s + self._next_backoff_s
        self.down = True
        return True

    @property
    def next_backoff_s(self) -> float:
        return self._next_backoff_s


def guarded_backend(spec: Any, camera_id: str, deadline_s: float, first_deadline_s: float) -> GuardedBackend:
    """The backend `spec` (a bundle DetectorSpec) names, built with `camera_id`'s settings, under the guard."""
    from towerkit.detect.registry import create_detector

    backend = create_detector(spec.backend, **spec.settings_for(camera_id))
    return GuardedBackend(backend, deadline_s, camera_id, first_deadline_s)


def default_deadline_s(fps: float) -> float:
    """Five frame intervals, but at least 1 s (a shared CPU can be slow for a frame without being hung)."""
    return max(1.0, 5.0 / fps)


class DetectorFaults:
    """The run's view of its cameras' detectors: which to run on a frame-set, what to say when one fails or comes
    back, and the end of the run when no camera with a live feed has a working detector."""

    def __init__(self, camera_ids: list[str], notify: Callable[[str], None], max_failures: int = 3,
                 backoff_s: float = 1.0, max_backoff_s: float = 60.0) -> None:
        self.health = {c: CameraHealth(max_failures, backoff_s, max_backoff_s) for c in camera_ids}
        self.notify = notify

    def runnable(self, images: dict[str, np.ndarray], t_s: float) -> dict[str, np.ndarray]:
        """The frame-set's images whose camera is up, or down and due for a retry."""
        return {c: image for c, image in images.items() if self.health[c].should_run(t_s)}

    def succeeded(self, camera_id: str, frame: int) -> None:
        if self.health[camera_id].succeeded():
            self.notify(f"camera {camera_id} detector back at frame {frame}")

    def failed(self, camera_id: str, frame: int, t_s: float, error: BaseException) -> None:
        health = self.health[camera_id]
        reason = " ".join(str(error).split()) if isinstance(error, BackendFault) else \
            f"{type(error).__name__}: {' '.join(str(error).split())}"
        was_down = health.down
        if health.failed(t_s, reason):
            what = "retry failed" if was_down else f"{health.failures_in_row} detector failures in a row"
            self.notify(f"camera {camera_id} down at frame {frame} ({what}; last: {reason}); "
                        f"retrying in {health.next_backoff_s:g} s")

    def require_live(self, live_cameras: Any, frame: int) -> None:
        """DetectorError (one line) when every camera whose feed is still live has its detector down."""
        live = sorted(live_cameras)
        if live and all(self.health[c].down for c in live):
            reasons = "; ".join(f"{c}: {self.health[c].last_reason}" for c in live)
            raise DetectorError(f"every camera's detector failed by frame {frame} ({reasons})")

    def failures(self) -> dict[str, int]:
        return {c: h.failures_total for c, h in self.health.items() if h.failures_total}
