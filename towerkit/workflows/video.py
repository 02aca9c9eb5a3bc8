"""The video stage of `towerkit benchmark paper` and `towerkit benchmark video` (issue 12 items 1 and 4): the paper's
Table II from rendered frames, a real detector and the trained model.

1. every test scenario of the dataset, every camera: the whole approach rendered at the cameras' 30 fps and run
   through the detection stage of `towerkit run` and the oracle (towerkit.workflows.video_streams: a pool of
   worker processes over the streams, results cached by content hash so a re-score does not re-render);
2. the chosen boxes onto the test frame-sets (`EvalSet.with_detections`), the reference run's estimator per
   frame-set (`towerkit.evaluate.suite.learned_result`, as Table II) and the causal track filter
   (`towerkit.evaluate.tracking.tracked_result`, its sigma table from the run's validation metrics), and the box
   EKF on the same boxes seeded by the per-frame positions (`towerkit.evaluate.box_ekf.box_ekf_result`);
3. the rows, the box errors against the renderer's truth and the box-level rows of the same run beside them
   (towerkit.evaluate.video), and three checks of issue 12 in the report's `checks`.

The estimator is the run's torch model, the one Table II scores (a bundle's ONNX copy is checked against it by the
demo and `bundle verify`).
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.descriptors import Registry
from towerkit.detect.backends.oracle import oracle_spec
from towerkit.detect.noise import NoiseConfig
from towerkit.detect.spec import DetectorSpec
from towerkit.errors import DataError
from towerkit.evaluate.paper import paper_row
from towerkit.evaluate.result import Check, EvaluationReport
from towerkit.evaluate.samples import EvalSet, eval_set_of
from towerkit.evaluate.stats import BIN_EDGES_NM, bin_labels, bin_title
from towerkit.evaluate.suite import Progress, learned_result
from towerkit.evaluate.box_ekf import BOX_EKF, box_ekf_result
from towerkit.evaluate.tracking import TRACKED, is_temporal, tracked_result
from towerkit.evaluate.video import (
    BOX_LEVEL_RATIO, StreamStat, VideoReport, box_error_bins, box_level_means, miss_notes, video_row,
)
from towerkit.sim.rendering.render import RenderConfig
from towerkit.track.box_ekf import BoxEkfConfig
from towerkit.track.config import WHITE_FRACTION
from towerkit.workflows.video_streams import StreamJob, StreamResult, oracle_seed, run_streams

DETECTOR_ROW = "{detector}, per frame"
DETECTOR_TRACKED = "{detector} + track filter"
ORACLE_ROW = "oracle, per frame"
ORACLE_TRACKED = "oracle + track filter"
BOX_EKF_ROW = "{detector} + box EKF"


class VideoConfig(BaseModel):
    """What the stage renders and detects. Defaults: every test scenario, both cameras, the whole approach at the
    cameras' rate, the default bundle detector (`contrast`, ROI mode), the renderer's default look."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    detector: DetectorSpec = DetectorSpec()
    render: RenderConfig = RenderConfig()
    #: Test scenarios to render (empty: all).
    scenarios: tuple[str, ...] = ()
    #: "val": render the named `scenarios` of the training split instead (choices are made on validation frames,
    #: never on test: `towerkit detect-errors compare`).
    split: Literal["test", "val"] = "test"
    #: Start where the approach is first this close to touchdown (None: its start) and render this long (None: to
    #: its end); for short checks only: Table II is the whole approach.
    start_nm: Annotated[float, Field(gt=0.0)] | None = None
    max_seconds: Annotated[float, Field(gt=0.0)] | None = None
    #: Worker processes over the streams (None: the benchmark's `threads`).
    workers: Annotated[int, Field(ge=1, le=64)] | None = None
    #: Read streams back from the cache where their content hash matches (`--reuse`).
    reuse: bool = False
    #: The box EKF rows (issue 13's second temporal estimator, seeded by the per-frame rows; None: none).
    box_ekf: BoxEkfConfig | None = BoxEkfConfig()

    def frames_text(self, fps: float) -> str:
        if self.start_nm is None and self.max_seconds is None:
            return f"every frame of each approach at {fps:g} fps"
        start = "its start" if self.start_nm is None else f"{self.start_nm:g} NM"
        length = "its end" if self.max_seconds is None else f"{self.max_seconds:g} s"
        return f"consecutive frames at {fps:g} fps from {start} for {length} of each approach (a short check, not " \
               "the whole approach)"


def _stretch(dtt_nm: np.ndarray, fps: float, config: VideoConfig) -> slice:
    start = 0 if config.start_nm is None else int(np.argmax(dtt_nm <= config.start_nm))
    stop = len(dtt_nm) if config.max_seconds is None else min(len(dtt_nm), start + int(round(config.max_seconds * fps)))
    return slice(start, stop)


def stream_jobs(dataset: Any, geometry: Any, config: VideoConfig) -> list[StreamJob]:
    """One job per (test scenario, camera) of the dataset, in (scenario, camera) order."""
    from towerkit.sim.observation.dataset import stored_trajectory

    if config.split == "val" and not config.scenarios:
        raise DataError("the video stage on validation frames needs the run's validation scenario ids")
    table = dataset.scenarios[(dataset.scenarios["split"] == "test") == (config.split == "test")]
    wanted = set(config.scenarios) or set(table["scenario_id"].astype(str))
    unknown = sorted(wanted - set(table["scenario_id"].astype(str)))
    if unknown:
        kind = "test" if config.split == "test" else "training-split"
        raise DataError(f"{dataset.root / 'scenarios.csv'}: {unknown} are not {kind} scenarios of this dataset")
    noise = NoiseConfig.model_validate(dataset.manifest["noise_model"]["config"])
    jobs = []
    for row in table.sort_values("scenario_id").itertuples(index=False):
        scenario = str(row.scenario_id)
        if scenario not in wanted:
            continue
        trajectory = stored_trajectory(dataset, scenario)
        frames = dataset.truth.loc[dataset.truth["scenario_id"] == scenario, "frame"].to_numpy(np.int64)
        window = _stretch(trajectory.dtt_nm, dataset.fps, config)
        for camera in geometry.cameras:
            jobs.append(StreamJob(scenario, camera, geometry.airport, dataset.aircraft_of(scenario), str(row.time_of_day),
                                  int(row.seed), frames[window], trajectory.slice(window.start, window.stop),
                                  config.render, config.detector,
                                  oracle_spec(oracle_seed(int(row.seed), camera.id), noise)))
    return jobs


def stream_sets(samples: EvalSet, results: list[StreamResult]) -> tuple[EvalSet, EvalSet, EvalSet]:
    """(the rendered frame-sets, with the detector's chosen boxes, with the oracle's): `samples` (a dataset's test
    EvalSet) restricted to the frames the streams rendered, its boxes replaced per camera slot."""
    row_of = {(s, int(f)): i for i, (s, f) in enumerate(zip(samples.scenario_id.tolist(), samples.frame.tolist()))}
    rendered = sorted({row_of[(r.scenario_id, int(f))] for r in results for f in r.frames})
    video = samples.take(np.asarray(rendered, np.int64))
    position = {row: k for k, row in enumerate(rendered)}
    shape = (len(video), len(video.camera_ids), 4)
    boxes = {"detector": np.full(shape, np.nan), "oracle": np.full(shape, np.nan)}
    for r in results:
        slot = video.camera_ids.index(r.camera_id)
        rows = np.array([position[row_of[(r.scenario_id, int(f))]] for f in r.frames], np.int64)
        boxes["detector"][rows, slot] = r.detector_xywh
        boxes["oracle"][rows, slot] = r.oracle_xywh
    return video, *(video.with_detections(b, np.isfinite(b).all(axis=2)) for b in boxes.values())  # type: ignore[return-value]


def _box_errors(jobs: list[StreamJob], results: list[StreamResult], detector: str) -> list[Any]:
    camera = np.concatenate([np.full(len(r.frames), r.camera_id, dtype=object) for r in results])
    tod = np.concatenate([np.full(len(r.frames), j.time_of_day, dtype=object) for j, r in zip(jobs, results)])
    dtt = np.concatenate([j.trajectory.dtt_nm for j in jobs])
    truth = np.concatenate([r.truth_xywh for r in results])
    visible = np.concatenate([r.visible for r in results])
    out = box_error_bins(detector, camera, tod, dtt, truth, visible, np.concatenate([r.detector_xywh for r in results]))
    oracle = box_error_bins("oracle", camera, tod, dtt, truth, visible, np.concatenate([r.oracle_xywh for r in results]))
    return out + [b for b in oracle if b.camera == "all" and b.time_of_day == "all"]


def _load() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return None


def run_video_stage(run_dir: Path, data_dir: Path, cache_dir: Path, box_level: EvaluationReport | None,
                    config: VideoConfig = VideoConfig(), registry: Registry | None = None,
                    progress: Progress | None = None, workers: int = 2) -> VideoReport:
    """The stage (module docstring) for the reference run `run_dir` on the test split of `data_dir`; streams are
    cached under `cache_dir`; `box_level` (the same run's box-level report) gives the rows beside the video's."""
    from towerkit.data import load_dataset
    from towerkit.workflows.evaluate_runs import geometry_of, load_positioner, tracker_for_run

    started, load_start = time.perf_counter(), _load()
    registry = registry or Registry.default()
    dataset = load_dataset(data_dir)
    detector = config.detector.backend
    geometry = geometry_of(dataset, registry)
    rates = sorted({float(c.fps) for c in geometry.cameras})
    if rates != [dataset.fps]:
        return VideoReport(status="skipped", detector=config.detector.model_dump(mode="json"),
                           reason=f"{data_dir / 'manifest.json'}: the dataset is sampled at {dataset.fps:g} fps, its "
                                  f"cameras run at {', '.join(f'{r:g}' for r in rates)} fps; the video stage renders "
                                  "every camera frame")
    jobs = stream_jobs(dataset, geometry, config)
    results, wall_s = run_streams(jobs, cache_dir, config.workers or workers, config.reuse, progress)
    video, by_detector, by_oracle = stream_sets(eval_set_of(dataset, "test" if config.split == "test" else None),
                                                results)

    timed: dict[str, float] = {}
    positioner = load_positioner(Path(run_dir), geometry)
    tracker, source = tracker_for_run(Path(run_dir))
    seed_noise = None if tracker.measurement is None else tracker.measurement.scaled(
        1.0 / WHITE_FRACTION, f"{tracker.measurement.source} / {WHITE_FRACTION:g} (full RMS)")
    ekf = config.box_ekf if seed_noise is not None and geometry.profile_up_m is not None else None
    rows = []
    for label, samples in ((detector, by_detector), ("oracle", by_oracle)):
        name = ORACLE_ROW if label == "oracle" else DETECTOR_ROW.format(detector=detector)
        t0 = time.perf_counter()
        learned = learned_result(name, positioner, geometry, samples)
        t1 = time.perf_counter()
        tracked_name = ORACLE_TRACKED if label == "oracle" else DETECTOR_TRACKED.format(detector=detector)
        tracked, _ = tracked_result(geometry.frame, samples, learned, tracker, tracked_name)
        t2 = time.perf_counter()
        rows += [video_row(name, label, "per frame", learned, samples),
                 video_row(tracked_name, label, "track filter", tracked, samples)]
        if ekf is not None and seed_noise is not None:
            by_ekf, _ = box_ekf_result(geometry, samples, learned, seed_noise, ekf)
            rows.append(video_row(BOX_EKF_ROW.format(detector=label), label, "box EKF", by_ekf, samples))
        t3 = time.perf_counter()
        timed["estimate"] = timed.get("estimate", 0.0) + t1 - t0
        timed["track"] = timed.get("track", 0.0) + t2 - t1
        timed["box_ekf"] = timed.get("box_ekf", 0.0) + t3 - t2
    t0 = time.perf_counter()
    box_errors = _box_errors(jobs, results, detector)
    reference = box_level.reference_method if box_level is not None else None
    means = box_level_means(box_level.nominal, [reference or "", TRACKED, BOX_EKF]) if box_level is not None else {}
    seconds = {"render": sum(r.render_s for r in results), "detect": sum(r.detect_s for r in results),
               "oracle": sum(r.oracle_s for r in results),
               **{f"{part}_cpu": sum(r.cpu.get(part, 0.0) for r in results) for part in ("render", "detect", "oracle")},
               "streams_wall": wall_s, **timed,
               "score": time.perf_counter() - t0}
    noise = NoiseConfig.model_validate(dataset.manifest["noise_model"]["config"])
    reference_means = means.get(reference or "", ())
    misses = miss_notes(rows, reference_means, box_errors, detector, noise.size_sigma_px, noise.size_sigma_frac)
    seconds["total"] = time.perf_counter() - started
    load_end = _load()
    return VideoReport(
        detector=config.detector.model_dump(mode="json"), oracle=jobs[0].oracle.model_dump(mode="json") if jobs else {},
        frames=config.frames_text(dataset.fps), scenarios=tuple(dict.fromkeys(j.scenario_id for j in jobs)),
        cameras=tuple(c.id for c in geometry.cameras), labels=tuple(bin_labels(BIN_EDGES_NM)), rows=tuple(rows),
        box_level=means, box_errors=tuple(box_errors),
        streams=tuple(StreamStat(scenario_id=j.scenario_id, camera_id=r.camera_id, time_of_day=j.time_of_day,
                                 frames=len(r.frames), cached=r.cached, render_s=round(r.render_s, 2),
                                 detect_s=round(r.detect_s, 2), oracle_s=round(r.oracle_s, 2),
                                 cpu_s={k: round(v, 2) for k, v in r.cpu.items()}, passes=r.passes())
                      for j, r in zip(jobs, results)),
        seconds={k: round(v, 1) for k, v in seconds.items()}, workers=config.workers or workers,
        load_average=None if load_start is None or load_end is None else (load_start, load_end),
        notes=(f"estimator: {run_dir} (torch); {source}", f"{len(video)} frame-sets rendered, {len(jobs)} streams",
               *misses),
    )


def video_checks(report: VideoReport) -> tuple[Check, ...]:
    """Issue 12's three checks on the detector's rows: per frame within 1.5x the box-level per frame in every bin,
    per frame at or below the paper at 2 NM, tracked at or below the box-level per frame in every bin."""
    if report.status != "scored" or not report.rows:
        return ()
    detector = report.detector.get("backend", "?")
    per_frame, tracked = report.row(DETECTOR_ROW.format(detector=detector)), report.row(DETECTOR_TRACKED.format(detector=detector))
    box = next((v for k, v in report.box_level.items() if not is_temporal(k)), None)
    checks = []

    def gaps(row: Any, limit: float) -> tuple[bool | None, str]:
        if row is None or box is None:
            return None, "no box-level row to compare with"
        pairs = [(b.label, b.euclidean_m.mean, ref) for b, ref in zip(row.bins, box) if b.located and ref]
        if not pairs:
            return None, "no bin has both"
        worst = max(pairs, key=lambda p: (p[1] or 0.0) / p[2])
        passed = all(m is not None and m <= limit * ref for _, m, ref in pairs)
        return passed, (f"worst {bin_title(worst[0])}: {worst[1]:.1f} m vs box level {worst[2]:.1f} m "
                        f"({worst[1] / worst[2]:.2f}x)")

    passed, detail = gaps(per_frame, BOX_LEVEL_RATIO)
    checks.append(Check(name=f"video: {detector} per frame within {BOX_LEVEL_RATIO:g}x the box-level per-frame "
                             "error in every bin", passed=passed, detail=detail))
    paper = paper_row(BIN_EDGES_NM[1])
    first = per_frame.bins[0] if per_frame is not None else None
    mean = None if first is None else first.euclidean_m.mean
    checks.append(Check(name=f"video: {detector} per frame at or below the paper at {bin_title(report.labels[0])} "
                             f"({paper.euclidean_m[0]:g} m)" if paper else "video: paper row",
                        passed=None if mean is None or paper is None else mean <= paper.euclidean_m[0],
                        detail="not scored" if mean is None else f"{mean:.1f} m"))
    passed, detail = gaps(tracked, 1.0)
    checks.append(Check(name=f"video: {detector} + track filter at or below the box-level per-frame error in every "
                             "bin", passed=passed, detail=detail))
    return tuple(checks)


def with_video(report: EvaluationReport, video: VideoReport) -> EvaluationReport:
    """The report with its `video` section, the stage's checks and its time."""
    checks = video_checks(video)
    names = {c.name for c in checks}
    return report.model_copy(update={
        "video": video, "checks": (*(c for c in report.checks if c.name not in names), *checks),
        "timings_s": {**report.timings_s, "video": video.seconds.get("total", 0.0)}})


def run_video_benchmark(bench_dir: Path, out_dir: Path, config: VideoConfig = VideoConfig(),
                        registry: Registry | None = None, progress: Progress | None = None,
                        workers: int = 2) -> EvaluationReport:
    """`towerkit benchmark video --from BENCH --out OUT`: the stage on a finished benchmark directory (its data/,
    runs/learned/ and metrics.json, only read) into OUT: metrics.json and report.md (BENCH's report with the video
    section), BENCH's figures and video.png, the stream cache under OUT/video/."""
    from towerkit.data import load_dataset
    from towerkit.evaluate.plots import FIGURE_CAPTIONS, plot_video
    from towerkit.evaluate.report import render_markdown
    from towerkit.evaluate.result import read_report
    from towerkit.files import write_text_atomic
    from towerkit.workflows.evaluate_runs import REFERENCE, refuse_seen_scenarios

    bench, out = Path(bench_dir), Path(out_dir)
    data_dir, run_dir, metrics = bench / "data", bench / "runs" / REFERENCE, bench / "metrics.json"
    for path, what in ((data_dir / "manifest.json", "dataset"), (run_dir / "config.json", "reference run"),
                       (metrics, "report")):
        if not path.is_file():
            raise DataError(f"{path}: missing; --from needs a finished `towerkit benchmark paper` directory ({what})")
    refuse_seen_scenarios({REFERENCE: run_dir}, load_dataset(data_dir).scenarios, data_dir)
    report = with_video(read_report(metrics), run_video_stage(run_dir, data_dir, out / "video", read_report(metrics),
                                                              config, registry, progress, workers))
    out.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, caption in FIGURE_CAPTIONS.items():
        if name != "video.png" and (bench / name).is_file() and bench.resolve() != out.resolve():
            shutil.copyfile(bench / name, out / name)
        if (out / name).is_file() and name != "video.png":
            figures.append((name, caption))
    path = plot_video(out / "video.png", report.video) if report.video is not None else None
    if path is not None:
        figures.append((path.name, FIGURE_CAPTIONS[path.name]))
    write_text_atomic(out / "metrics.json", report.to_json())
    write_text_atomic(out / "report.md", render_markdown(report, figures))
    return report


__all__ = ["VideoConfig", "run_video_benchmark", "run_video_stage", "stream_jobs",
           "stream_sets", "video_checks", "with_video"]
