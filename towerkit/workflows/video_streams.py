"""The video stage's per-stream work: one (test scenario, camera) rendered and detected, frame by frame, in memory.

A stream is every trajectory sample of the approach at the cameras' 30 fps, in order (the detection stage is
stateful: its running mean and ROI follow consecutive frames, so a stream cannot be split), rendered by
`towerkit.sim.rendering.render.render_frames` with the scenario's time of day and seed (as
`towerkit.sim.rendering.dataset_video` renders a dataset) and handed, without a codec (mp4v erases faint targets,
docs/RENDER.md), to
- the detection stage of `towerkit run` (`towerkit.detect.stage.detection_stage` of the DetectorSpec: running mean,
  tiles / ROI, box selection), and
- the oracle (`towerkit.detect.backends.oracle.oracle_spec`: the renderer's truth boxes, `observe_boxes`, through the
  box-level noise model the model learnt from) in a stage of its own.
Only the chosen box per frame is kept. Streams run in a pool of worker processes (`run_streams`); each result is
cached under a content hash of everything that makes its boxes (`stream_key`), so a re-score reads them back.
"""

from __future__ import annotations

import hashlib
import json
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from towerkit.descriptors import Airport, Camera, descriptor_sha256
from towerkit.detect.spec import DetectorSpec
from towerkit.files import write_csv_atomic, write_json_atomic
from towerkit.sim.flight.trajectory import TRAJECTORY_FIELDS, Trajectory
from towerkit.sim.rendering.render import RenderConfig

#: Called after each stream: (scenario_id/camera_id, streams done, streams in all).
StreamProgress = Callable[[str, int, int], None]
#: Bumped when the cache files' layout changes.
CACHE_VERSION = 1
XYWH = ("x_px", "y_px", "w_px", "h_px")
PASS_CODES = ("none", "direct", "full", "roi")


@dataclass(frozen=True)
class StreamJob:
    """One camera of one test approach: what is rendered and how it is detected."""

    scenario_id: str
    camera: Camera
    airport: Airport
    aircraft: str
    time_of_day: str
    #: The scenario's seed (scenarios.csv): the renderer's sensor noise.
    seed: int
    #: Dataset frame numbers of the trajectory's samples (truth.csv `frame`).
    frames: np.ndarray
    trajectory: Trajectory
    render: RenderConfig
    detector: DetectorSpec
    oracle: DetectorSpec

    @property
    def name(self) -> str:
        return f"{self.scenario_id}/{self.camera.id}"


@dataclass(frozen=True)
class StreamResult:
    """Per frame of one stream: the true box and whether it is visible, the detector's chosen box (NaN: none),
    its number of detections and which pass ran, the oracle's chosen box. Seconds per part, wall clock in the
    worker (`*_s`: on a loaded machine, time waiting for a core included) and CPU time of the worker (`cpu`:
    part -> seconds, what the part costs whatever else runs)."""

    scenario_id: str
    camera_id: str
    frames: np.ndarray
    truth_xywh: np.ndarray
    visible: np.ndarray
    detector_xywh: np.ndarray
    detector_count: np.ndarray
    detector_pass: np.ndarray
    oracle_xywh: np.ndarray
    render_s: float
    detect_s: float
    oracle_s: float
    cpu: dict[str, float] = field(default_factory=dict)
    cached: bool = False

    def passes(self) -> dict[str, int]:
        kinds, counts = np.unique(self.detector_pass.astype(str), return_counts=True)
        return {str(k): int(c) for k, c in zip(kinds, counts)}


def oracle_seed(scenario_seed: int, camera_id: str) -> int:
    """The oracle's noise seed of one stream: independent per scenario and camera, the same on every run."""
    return (int(scenario_seed) ^ zlib.crc32(camera_id.encode())) & 0x7FFF_FFFF_FFFF_FFFF


def code_sha256() -> str:
    """Hash of the code and libraries that make a stream's boxes (towerkit's camera, geo, detect and sim packages,
    OpenCV and numpy versions): a changed renderer or detector misses the cache instead of reusing stale boxes."""
    import cv2

    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256(f"{cv2.__version__} {np.__version__}".encode())
    for path in sorted(p for d in ("camera", "geo", "detect", "sim") for p in (root / d).rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def stream_key(job: StreamJob, code: str) -> str:
    """sha256 of the stream's inputs: scenario truth, camera and airport descriptors, type, time, seed, render
    config, detector and oracle specs, and `code` (`code_sha256`)."""
    payload = {
        "version": CACHE_VERSION, "scenario": job.scenario_id, "camera_sha256": descriptor_sha256(job.camera),
        "airport_sha256": descriptor_sha256(job.airport), "aircraft": job.aircraft, "time_of_day": job.time_of_day,
        "seed": int(job.seed), "render": job.render.model_dump(mode="json"),
        "detector": job.detector.model_dump(mode="json"), "oracle": job.oracle.model_dump(mode="json"), "code": code,
    }
    digest = hashlib.sha256(json.dumps(payload, sort_keys=True).encode())
    digest.update(np.ascontiguousarray(job.frames, np.int64).tobytes())
    for name in TRAJECTORY_FIELDS:
        digest.update(np.ascontiguousarray(getattr(job.trajectory, name), np.float64).tobytes())
    return digest.hexdigest()


def run_stream(job: StreamJob) -> StreamResult:
    """Render the stream and run both stages over it (see the module docstring); frames are dropped as they go."""
    from towerkit.camera import CameraModel
    from towerkit.detect.registry import create_detector
    from towerkit.detect.stage import DetectionStage, detection_stage
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.observation.observe import observe_boxes
    from towerkit.sim.rendering.render import camera_background, render_frames

    camera = CameraModel.from_descriptor(job.camera, job.airport)
    aircraft = aircraft_type(job.aircraft)
    started, cpu_started = time.perf_counter(), time.process_time()
    background = camera_background(camera, job.time_of_day, job.render)
    truth, visible = observe_boxes(job.trajectory, camera, aircraft)  # the renderer's truth (it projects the same)
    truth, visible = np.asarray(truth, np.float64), np.asarray(visible, bool)
    frames = render_frames(job.trajectory, camera, aircraft, job.time_of_day, seed=job.seed, config=job.render,
                           background=background)
    render_s, render_cpu = time.perf_counter() - started, time.process_time() - cpu_started
    stage = detection_stage(job.detector, camera.id)
    oracle = DetectionStage(create_detector(job.oracle.backend, truth=lambda i: (truth[i:i + 1], visible[i:i + 1]),
                                            **job.oracle.settings_for(camera.id)), job.oracle)
    n = len(job.trajectory)
    chosen, oracle_chosen = np.full((n, 4), np.nan), np.full((n, 4), np.nan)
    count, passes = np.zeros(n, np.int64), np.zeros(n, np.int8)
    detect_s = oracle_s = detect_cpu = oracle_cpu = 0.0
    for k in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        image = next(frames)
        t1, c1 = time.perf_counter(), time.process_time()
        found = stage(image)
        t2, c2 = time.perf_counter(), time.process_time()
        by_oracle = oracle(image)
        t3, c3 = time.perf_counter(), time.process_time()
        render_s, detect_s, oracle_s = render_s + t1 - t0, detect_s + t2 - t1, oracle_s + t3 - t2
        render_cpu, detect_cpu, oracle_cpu = render_cpu + c1 - c0, detect_cpu + c2 - c1, oracle_cpu + c3 - c2
        count[k] = len(found.detections)
        passes[k] = PASS_CODES.index(stage.last_pass) if stage.last_pass in PASS_CODES else 0
        if found.chosen is not None:
            chosen[k] = found.chosen_xywh
        if by_oracle.chosen is not None:
            oracle_chosen[k] = by_oracle.chosen_xywh
    return StreamResult(job.scenario_id, camera.id, np.asarray(job.frames, np.int64), truth, visible, chosen, count,
                        np.array(PASS_CODES, dtype=object)[passes], oracle_chosen, render_s, detect_s, oracle_s,
                        {"render": render_cpu, "detect": detect_cpu, "oracle": oracle_cpu})


def _paths(cache_dir: Path, job: StreamJob, key: str) -> tuple[Path, Path]:
    stem = f"{job.scenario_id}-{job.camera.id}-{key[:16]}"
    return cache_dir / f"{stem}.csv", cache_dir / f"{stem}.json"


def write_cached(cache_dir: Path, job: StreamJob, key: str, result: StreamResult) -> None:
    """The stream's boxes as CSV and its key and seconds as JSON (written last: a stream with both is complete)."""
    import pandas as pd

    columns: dict[str, np.ndarray] = {"frame": result.frames, "visible": result.visible.astype(np.int64)}
    for prefix, boxes in (("true", result.truth_xywh), ("det", result.detector_xywh), ("oracle", result.oracle_xywh)):
        columns.update({f"{prefix}_{name}": boxes[:, i] for i, name in enumerate(XYWH)})
    columns.update(det_count=result.detector_count, det_pass=result.detector_pass.astype(str))
    table, meta = _paths(cache_dir, job, key)
    write_csv_atomic(table, pd.DataFrame(columns), float_format="%.17g")  # exact: a re-score is identical
    write_json_atomic(meta, {"key": key, "scenario_id": job.scenario_id, "camera_id": job.camera.id,
                             "frames": len(result.frames), "render_s": result.render_s, "detect_s": result.detect_s,
                             "oracle_s": result.oracle_s, "cpu": result.cpu})


def read_cached(cache_dir: Path, job: StreamJob, key: str) -> StreamResult | None:
    """The cached result of `job` under `key`, or None when there is none (or it does not match the job's frames)."""
    import pandas as pd

    table, meta = _paths(cache_dir, job, key)
    if not (table.is_file() and meta.is_file()):
        return None
    info = json.loads(meta.read_text(encoding="utf-8"))
    rows = pd.read_csv(table, keep_default_na=False, na_values=[""])
    if info.get("key") != key or not np.array_equal(rows["frame"].to_numpy(np.int64), np.asarray(job.frames, np.int64)):
        return None

    def boxes(prefix: str) -> np.ndarray:
        return rows[[f"{prefix}_{name}" for name in XYWH]].to_numpy(np.float64)

    return StreamResult(job.scenario_id, job.camera.id, rows["frame"].to_numpy(np.int64), boxes("true"),
                        rows["visible"].to_numpy(bool), boxes("det"), rows["det_count"].to_numpy(np.int64),
                        rows["det_pass"].astype(str).to_numpy(object), boxes("oracle"), float(info["render_s"]),
                        float(info["detect_s"]), float(info["oracle_s"]),
                        {k: float(v) for k, v in info.get("cpu", {}).items()}, cached=True)


def _init_worker() -> None:
    """One OpenCV thread per worker process: the pool is the parallelism (no oversubscription of the cores)."""
    import cv2

    cv2.setNumThreads(1)


def run_streams(jobs: Sequence[StreamJob], cache_dir: Path, workers: int, reuse: bool,
                progress: StreamProgress | None = None) -> tuple[list[StreamResult], float]:
    """Every job's result in job order, from the cache (with `reuse`) or computed in a pool of `workers` processes
    (in this process when one worker or one job); each computed result is cached. Returns (results, wall seconds)."""
    started = time.perf_counter()
    code = code_sha256()
    keys = [stream_key(job, code) for job in jobs]
    results: list[StreamResult | None] = [read_cached(cache_dir, j, k) if reuse else None for j, k in zip(jobs, keys)]
    todo = [i for i, r in enumerate(results) if r is None]
    done = len(jobs) - len(todo)

    def finished(i: int, result: StreamResult) -> None:
        nonlocal done
        write_cached(cache_dir, jobs[i], keys[i], result)
        results[i] = result
        done += 1
        if progress is not None:
            progress(f"video: {jobs[i].name}", done, len(jobs))

    if progress is not None:
        progress("video: render and detect", done, len(jobs))
    if workers <= 1 or len(todo) <= 1:
        for i in todo:
            finished(i, run_stream(jobs[i]))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn: the parent may hold torch's and OpenCV's threads, which a forked child must not inherit
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(min(workers, len(todo)), mp_context=context, initializer=_init_worker) as pool:
            futures = {pool.submit(run_stream, jobs[i]): i for i in todo}
            for future in as_completed(futures):
                finished(futures[future], future.result())
    return [r for r in results if r is not None], time.perf_counter() - started


__all__ = ["StreamJob", "StreamResult", "code_sha256", "oracle_seed", "read_cached", "run_stream", "run_streams",
           "stream_key", "write_cached"]
