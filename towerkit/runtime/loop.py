"""The live runtime: frame-sets in, one WGS84 position per frame-set out. onnxruntime + OpenCV; never torch.

    feeds (a reader thread per camera, in step; decoded to grey for a grey-reading backend, towerkit.detect.decode)
        -> detection stage per camera (a thread per camera; towerkit.detect.stage) -> one box per camera
        -> OnnxPositioner (calibration graphs + estimator; runway-frame metres) -> track filter (towerkit.track,
        runway metres; on by default, the per-frame position kept in raw_*) -> WGS84, once per frame-set (pyproj)
        -> sinks (+ annotation)

`run_video` reads camera videos (files or stream URLs); `run_detections` replays a detections CSV through the
same positioner and filter (`towerkit.runtime.rows.RowBuilder`), so both give the same rows. latency_ms of a row
is the time from the frame-set being complete (every live camera's frame decoded, or the CSV rows read) to its
row being ready (position, filter and WGS84 conversion).

Example::

    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_video

    bundle = open_bundle("WSSS-02L.tkb")
    sink = open_sink("tracks.csv", bundle.manifest.output.with_height)
    summary = run_video(bundle, {"wsss-cam1": "cam1.mp4", "wsss-cam2": "cam2.mp4"}, [sink])
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AwareDatetime, BaseModel, ConfigDict, Field

from towerkit.bundle.load import Bundle
from towerkit.bundle.verify import require_trusted
from towerkit.detect.decode import grey_source
from towerkit.detect.detections import Detections
from towerkit.detect.roi import BoxSelector
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.stage import DetectionStage, StageResult
from towerkit.errors import DataError
from towerkit.runtime.feeds import FeedSet, FrameSource, ThreadedFeed, is_stream_url, open_video, video_properties
from towerkit.runtime.guard import DetectorFaults, default_deadline_s, guarded_backend, valid_boxes
from towerkit.runtime.merge import merge_by_time
from towerkit.runtime.outputs import PositionRow, Sink
from towerkit.runtime.replay import DetectionReplay, ReplayFrame, ReplayLimits
from towerkit.runtime.rows import RowBuilder
from towerkit.runtime.time_utc import UtcClock
from towerkit.runtime.timing import StageTimes
from towerkit.runtime.smoothing import SmoothingSink
from towerkit.bundle.training_boxes import detector_mismatch
from towerkit.runtime.box_ekf_stage import BoxEkfStage
from towerkit.runtime.tracking import TrackStage
from towerkit.runtime.volume import ApproachVolume, VolumeGate
from towerkit.track import TrackerConfig

Notify = Callable[[str], None]


class RuntimeConfig(BaseModel):
    """Runtime knobs (the bundle fixes the models and the detector; these fix how they are run here)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    onnx_threads: Annotated[int, Field(ge=1, le=64)] = 1
    stall_timeout_s: Annotated[float, Field(gt=0)] = 5.0
    first_frame_timeout_s: Annotated[float, Field(gt=0)] = 30.0
    buffer_frames: Annotated[int, Field(ge=1, le=256)] = 4
    max_frames: Annotated[int, Field(gt=0)] | None = None
    #: Per-call deadline of the detector backend (towerkit.runtime.guard); None: 5 frame intervals, at least 1 s.
    #: The first call of each camera gets `first_frame_timeout_s` (models load, kernels compile).
    detector_deadline_s: Annotated[float, Field(gt=0)] | None = None
    #: A camera's detector is down after this many failed frame-sets in a row, then retried with a backoff
    #: doubling from `retry_backoff_s` to `max_retry_backoff_s` (stream time).
    max_detector_failures: Annotated[int, Field(ge=1, le=1000)] = 3
    retry_backoff_s: Annotated[float, Field(gt=0)] = 1.0
    max_retry_backoff_s: Annotated[float, Field(gt=0)] = 60.0
    #: Estimates outside this box of the runway frame are withheld (towerkit.runtime.volume).
    approach: ApproachVolume = ApproachVolume()
    #: Limits of a replayed detections CSV (towerkit.runtime.replay).
    replay: ReplayLimits = ReplayLimits()
    parallel_detection: bool = True
    detector_settings: dict[str, Any] = {}
    #: Run with this detector stage instead of the bundle's (e.g. the oracle on a clip's truth, another plugin).
    detector: DetectorSpec | None = None
    #: Filter the positions over time (causal Kalman filter, towerkit.track); the per-frame estimate stays in raw_*.
    track: bool = True
    #: The filter; its sigma table defaults to the bundle manifest's validation metrics per distance bin.
    tracker: TrackerConfig = TrackerConfig()
    #: Which temporal estimator makes the tracked position (`--temporal`): the track filter over the per-frame
    #: estimate, or the box EKF on every camera's box seeded by it (towerkit.runtime.box_ekf_stage; needs the
    #: bundle's aircraft shape).
    temporal: Literal["track", "box-ekf"] = "track"
    #: Replay and analysis (`--smooth-s S`): the outputs get each row S seconds late with the fixed-lag smoother's
    #: position (towerkit.runtime.smoothing; `smooth_lag_s` in every row); None: live rows, the causal filter.
    smooth_lag_s: Annotated[float, Field(gt=0.0, le=60.0)] | None = None
    #: The aircraft's type code from the flight plan (`--aircraft-type`): the type input (Positioner.size_scale);
    #: None: the model reads the size from the boxes as it was trained.
    aircraft_type: str | None = None
    #: time_utc = start_utc + t_s (a recording's start, `--start-time`); without it live feeds use the wall clock
    #: (`wall_clock`; None: `run_video` turns it on for stream URLs) and files leave time_utc empty.
    start_utc: AwareDatetime | None = None
    wall_clock: bool | None = None

    def clock(self) -> UtcClock:
        return UtcClock(self.start_utc, bool(self.wall_clock))

    def detector_spec(self, bundle: Bundle) -> DetectorSpec:
        """The detector stage to run: the override or the bundle's, with `detector_settings` applied on top."""
        return (self.detector or bundle.detector).with_settings(self.detector_settings)


@dataclass
class RunSummary:
    """What a run did: frame-sets processed and located, dropped cameras (why), per-stage times."""

    frames: int = 0
    located: int = 0
    wall_s: float = 0.0
    dropped: dict[str, str] = field(default_factory=dict)
    stages: dict[str, dict[str, float]] = field(default_factory=dict)
    passes: dict[str, int] = field(default_factory=dict)
    #: Per camera: failed detector calls (raised, hung, garbage) and boxes discarded as invalid.
    detector_failures: dict[str, int] = field(default_factory=dict)
    rejected_boxes: dict[str, int] = field(default_factory=dict)
    #: Estimates withheld because they were outside the approach volume.
    refused_positions: int = 0

    @property
    def frame_sets_per_s(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0

    def count(self, row: PositionRow, on_row: Callable[[PositionRow], None] | None, max_frames: int | None) -> bool:
        """Count one written row and hand it to `on_row`; True once `max_frames` frame-sets are done (stop)."""
        self.frames += 1
        self.located += row.located
        if on_row is not None:
            on_row(row)
        return max_frames is not None and self.frames >= max_frames


def _camera_fps(bundle: Bundle, camera_ids: Sequence[str]) -> float:
    rates = {bundle.camera(c).fps for c in camera_ids}
    if len(rates) != 1:
        raise DataError(f"cameras {list(camera_ids)} have different frame rates {sorted(rates)}; they must be read in step")
    return rates.pop()


def check_cameras(bundle: Bundle, camera_ids: Sequence[str]) -> None:
    unknown = sorted(set(camera_ids) - set(bundle.camera_ids))
    if unknown:
        raise DataError(f"camera(s) {unknown} are not in the bundle (its cameras: {', '.join(bundle.camera_ids)})")
    if not camera_ids:
        raise DataError(f"no camera feed given; the bundle's cameras are {', '.join(bundle.camera_ids)}")


def run_video(bundle: Bundle, videos: Mapping[str, str | Path], sinks: Sequence[Sink],
              config: RuntimeConfig = RuntimeConfig(), notify: Notify = print, annotate: Path | None = None,
              on_row: Callable[[PositionRow], None] | None = None,
              truth: Mapping[int, tuple[float, float, float]] | None = None) -> RunSummary:
    """Run the bundle over camera videos (camera id -> file or URL); see the module docstring. `truth`
    (frame -> lat, lon, h_ell) only adds the true position to the annotated video. A run that fails before its
    first frame (unknown camera, unreadable video) aborts the sinks: no empty output file is left behind. A stream
    URL that cannot be opened is left out with a warning when other cameras remain."""
    sources: dict[str, FrameSource] = {}
    if config.wall_clock is None and any(is_stream_url(str(p)) for p in videos.values()):
        config = config.model_copy(update={"wall_clock": True})  # live feeds: time_utc from the wall clock
    try:
        check_cameras(bundle, list(videos))
        fps = _camera_fps(bundle, list(videos))
        for camera_id, path in sorted(videos.items()):
            try:
                capture = open_video(path)
            except DataError as exc:  # a live feed that is down must not refuse the other cameras
                if not is_stream_url(str(path)) or len(videos) == 1:
                    raise
                notify(f"camera {camera_id}: {exc}; running without it")
                continue
            sources[camera_id] = capture
            video_fps, _ = video_properties(capture)
            if video_fps and abs(video_fps - fps) > 0.01 * fps:
                notify(f"camera {camera_id}: {path} plays at {video_fps:g} fps but the camera descriptor says {fps:g}; "
                       f"timestamps use {fps:g}")
        if not sources:
            raise DataError(f"no camera feed could be opened ({', '.join(sorted(videos))})")
    except BaseException:
        for capture in sources.values():
            capture.release()
        _abort_all(sinks)
        raise
    return run_sources(bundle, sources, sinks, config, notify, annotate, on_row, truth)


def run_sources(bundle: Bundle, sources: Mapping[str, FrameSource], sinks: Sequence[Sink],
                config: RuntimeConfig = RuntimeConfig(), notify: Notify = print, annotate: Path | None = None,
                on_row: Callable[[PositionRow], None] | None = None,
                truth: Mapping[int, tuple[float, float, float]] | None = None) -> RunSummary:
    """`run_video` over already opened frame sources (anything with read()/release(), e.g. cv2.VideoCapture)."""
    try:
        check_cameras(bundle, list(sources))
        fps = _camera_fps(bundle, list(sources))
        spec = config.detector_spec(bundle)
        require_trusted(bundle, config.onnx_threads)
        mismatch = detector_mismatch(bundle.manifest.training, spec)
        if mismatch is not None:
            notify(mismatch)
        deadline = config.detector_deadline_s or default_deadline_s(fps)
        backends = {c: guarded_backend(spec, c, deadline, config.first_frame_timeout_s) for c in sorted(sources)}
        detectors = {c: DetectionStage(backend, spec) for c, backend in backends.items()}
        # a grey-reading backend gets the decoder's luma: no colour conversion of whole frames (detect.decode)
        sources = {c: grey_source(s) if detectors[c].accepts_grey else s for c, s in sources.items()}
        builder, gate, sinks = _row_stages(bundle, config, notify, sinks)
        clock = config.clock()
        annotator = None
        if annotate is not None:
            from towerkit.runtime.annotate import Annotator

            annotator = Annotator(annotate, bundle, sorted(sources), fps, truth)
    except BaseException:
        for source in sources.values():
            source.release()
        _abort_all(sinks)
        raise
    sizes = {c: (bundle.camera(c).intrinsics.width_px, bundle.camera(c).intrinsics.height_px) for c in sources}
    feeds = FeedSet({c: ThreadedFeed(c, s, config.buffer_frames) for c, s in sources.items()}, fps, sizes,
                    config.stall_timeout_s, config.first_frame_timeout_s, notify)
    summary, times = RunSummary(), StageTimes()
    passes: dict[str, int] = {}
    faults = DetectorFaults(sorted(sources), notify, config.max_detector_failures, config.retry_backoff_s,
                            config.max_retry_backoff_s)
    # one detection thread per camera: its stage (stateful: running mean, track) sees its frames in order on one
    # thread, beside its own reader thread; OpenCV and numpy release the GIL, so cameras detect in parallel
    workers = {c: ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"detect-{c}") for c in sorted(sources)} \
        if config.parallel_detection and len(sources) > 1 else None

    def detect(camera_id: str, image: np.ndarray) -> tuple[StageResult, float]:
        started = time.perf_counter()
        found = detectors[camera_id](image)
        return found, time.perf_counter() - started

    started = time.perf_counter()
    try:
        for frameset in feeds:
            times.add("wait_for_frames", frameset.wait_s)
            images = faults.runnable(frameset.images, frameset.t_s)
            if workers is not None:
                futures = {c: workers[c].submit(detect, c, image) for c, image in images.items()}
                outcomes = {c: _outcome(f.result) for c, f in futures.items()}
            else:
                outcomes = {c: _outcome(lambda c=c, image=image: detect(c, image)) for c, image in images.items()}
            detections: dict[str, Detections] = {}
            chosen: dict[str, np.ndarray] = {}
            for camera_id, (found, error) in sorted(outcomes.items()):
                if error is not None:
                    faults.failed(camera_id, frameset.frame_index, frameset.t_s, error)
                    continue
                faults.succeeded(camera_id, frameset.frame_index)
                result, seconds = found
                kind = detectors[camera_id].last_pass
                times.add(f"detect[{kind}]", seconds)
                passes[kind] = passes.get(kind, 0) + 1
                detections[camera_id] = result.detections
                if result.chosen is not None:
                    chosen[camera_id] = result.chosen_xywh
            faults.require_live(feeds.feeds, frameset.frame_index)
            row = gate.apply(builder.build(frameset.frame_index, frameset.t_s, chosen, frameset.ready_s, times))
            row = replace(row, time_utc=clock.stamp(frameset.t_s, frameset.ready_s),
                          camera_status=";".join(f"{c}={s}" for c, s in frameset.status.items()))
            written = time.perf_counter()
            for sink in sinks:
                sink.write(row)
            times.add("write", time.perf_counter() - written)
            if annotator is not None:
                drawn = time.perf_counter()
                annotator.add(frameset.images, detections, chosen, row)
                times.add("annotate", time.perf_counter() - drawn)
            times.add("latency", row.latency_ms / 1000.0)
            if summary.count(row, on_row, config.max_frames):
                break
    except BaseException as error:
        _finish(feeds, workers, backends.values(), wait=False)
        _stop_outputs(sinks, annotator, summary, error, notify)
        raise
    _finish(feeds, workers, backends.values())
    _close_all(sinks, annotator)
    summary.wall_s = time.perf_counter() - started
    summary.dropped = dict(feeds.dropped)
    summary.stages = times.summary()
    summary.passes = passes
    summary.detector_failures = faults.failures()
    summary.rejected_boxes = {c: b.rejected_boxes for c, b in backends.items() if b.rejected_boxes}
    summary.refused_positions = gate.refused
    return summary


def _row_stages(bundle: Bundle, config: RuntimeConfig, notify: Notify, sinks: Sequence[Sink]
                ) -> tuple[RowBuilder, VolumeGate, Sequence[Sink]]:
    """The row builder (positioner + track stage), the approach-volume gate, and the sinks (behind the smoothing
    sink with `smooth_lag_s`)."""
    if config.smooth_lag_s is not None and not config.track:
        raise DataError("--smooth-s smooths the track filter's positions: it cannot run with --no-track")
    if config.temporal == "box-ekf" and config.smooth_lag_s is not None:
        raise DataError("--smooth-s smooths the track filter's positions: it cannot run with --temporal box-ekf")
    if config.temporal == "box-ekf" and not config.track:
        raise DataError("--temporal box-ekf is a temporal estimator: it cannot run with --no-track")
    track: TrackStage | BoxEkfStage | None = None
    if config.track and config.temporal == "box-ekf":
        track = BoxEkfStage(bundle, config.tracker, notify)
    elif config.track:
        track = TrackStage(bundle, config.tracker, notify, config.smooth_lag_s)
    builder = RowBuilder(bundle, config.onnx_threads, track, config.aircraft_type)
    gate = VolumeGate(config.approach, bundle.runway_frame().threshold_h_ell_m, notify)
    if isinstance(track, TrackStage) and track.smoother is not None:
        sinks = [SmoothingSink(sinks, builder, track, gate)]
    return builder, gate, sinks


def _finish(feeds: FeedSet, workers: Mapping[str, ThreadPoolExecutor] | None, backends: Any = (),
            wait: bool = True) -> None:
    """Stop the feeds, the detection threads and the guards' workers (without waiting when interrupted)."""
    feeds.close()
    for worker in (workers or {}).values():
        worker.shutdown(wait=wait, cancel_futures=True)
    for backend in backends:
        backend.close()


def _stop_outputs(sinks: Sequence[Sink], annotator: Any, summary: RunSummary, error: BaseException,
                  notify: Notify) -> None:
    """A run that did not complete: nothing was written -> no output left; otherwise every output stays at its
    `.partial` name (never the final one) and one status line says where the run stopped and why."""
    if summary.frames == 0:
        _abort_all(sinks)
        if annotator is not None:
            annotator.close(complete=False, keep=False)
        return
    kept = []
    for sink in sinks:
        several = getattr(sink, "interrupt_paths", None)
        if several is not None:
            kept.extend(str(p) for p in several())
            continue
        interrupt = getattr(sink, "interrupt", None)
        partial = interrupt() if interrupt is not None else None
        if partial is not None:
            kept.append(str(partial))
    if annotator is not None:
        kept.append(str(annotator.close(complete=False)))
    reason = "interrupted" if isinstance(error, KeyboardInterrupt) else " ".join(str(error).split())[:300] or \
        type(error).__name__
    notify(f"run stopped after {summary.frames} frame-sets ({reason}); incomplete output kept in "
           f"{', '.join(kept) or 'the stream'}; the final name was not written")


def _outcome(call: Callable[[], Any]) -> tuple[Any, BaseException | None]:
    try:
        return call(), None
    except Exception as exc:  # noqa: BLE001 - a failing camera is dropped, the others go on
        return None, exc


def _abort_all(sinks: Sequence[Sink]) -> None:
    for sink in sinks:
        abort = getattr(sink, "abort", None)
        if abort is not None:
            abort()


def _close_all(sinks: Sequence[Sink], annotator: Any) -> None:
    """Close every output even when one fails, then re-raise the first failure."""
    failure: BaseException | None = None
    for closer in [*(s.close for s in sinks), *([annotator.close] if annotator is not None else [])]:
        try:
            closer()
        except BaseException as exc:  # noqa: BLE001
            failure = failure or exc
    if failure is not None:
        raise failure


def run_detections(bundle: Bundle, path: Path | str | Sequence[Path | str], sinks: Sequence[Sink],
                   config: RuntimeConfig = RuntimeConfig(), notify: Notify = print,
                   on_row: Callable[[PositionRow], None] | None = None) -> RunSummary:
    """Replay a detections CSV (docs/RUNTIME.md), or several merged by time (towerkit.runtime.merge), through the
    positioner and filter, streamed (towerkit.runtime.replay): one row per frame from the first to the last frame;
    frames without rows are frame-sets nobody detected anything in. Boxes outside their camera's image are
    discarded and counted."""
    paths = [path] if isinstance(path, (str, Path)) else list(path)
    try:
        require_trusted(bundle, config.onnx_threads)
        rates = [bundle.camera(c).fps for c in bundle.camera_ids]
        replays = [DetectionReplay(p, max(rates), config.replay, notify) for p in paths]
        builder, gate, sinks = _row_stages(bundle, config, notify, sinks)
        clock = config.clock()
        gate_px = config.detector_spec(bundle).roi.gate_px  # the video run's stage chooses with the same gate
        frames = merge_by_time(replays, paths, max(rates))
    except BaseException:
        _abort_all(sinks)
        raise
    selectors: dict[str, BoxSelector] = {}
    sizes = {c: (bundle.camera(c).intrinsics.width_px, bundle.camera(c).intrinsics.height_px) for c in bundle.camera_ids}
    rejected: dict[str, int] = {}
    summary, times = RunSummary(), StageTimes()
    started = time.perf_counter()
    try:
        for frame_index, t_s, per_camera in _replayed_frames(bundle, frames):
            ready = time.perf_counter()
            chosen = {}
            for camera_id, (boxes, scores) in per_camera.items():
                found, bad = valid_boxes(Detections(boxes, scores), *sizes[camera_id])
                if bad:
                    if not rejected:
                        notify(f"frame {frame_index}: camera {camera_id}: {bad} box(es) outside the camera's image "
                               "discarded")
                    rejected[camera_id] = rejected.get(camera_id, 0) + bad
                choice = selectors.setdefault(camera_id, BoxSelector(gate_px)).choose(found.xywh, found.score)
                if choice is not None:
                    chosen[camera_id] = found.xywh[choice].astype(np.float64)
            row = gate.apply(builder.build(frame_index, t_s, chosen, ready, times))
            row = replace(row, time_utc=clock.stamp(t_s, ready))
            for sink in sinks:
                sink.write(row)
            if summary.count(row, on_row, config.max_frames):
                break
    except BaseException as error:
        _stop_outputs(sinks, None, summary, error, notify)
        raise
    _close_all(sinks, None)
    summary.wall_s = time.perf_counter() - started
    summary.stages = times.summary()
    summary.rejected_boxes = rejected
    summary.refused_positions = gate.refused
    return summary


def _replayed_frames(bundle: Bundle, replay: Iterable[ReplayFrame]):
    """(frame_index, t_s, camera_id -> (boxes, scores)) for every frame from the CSV's first to its last (gaps
    filled with empty frame-sets at frame / fps); unknown cameras are a DataError at their first row."""
    previous: int | None = None
    fps: float | None = None
    for item in replay:
        check_cameras(bundle, list(item.cameras))
        if fps is None:
            fps = _camera_fps(bundle, list(item.cameras))
        if previous is not None:
            for frame_index in range(previous + 1, item.frame):
                yield frame_index, frame_index / fps, {}
        yield item.frame, item.t_s, item.cameras
        previous = item.frame
