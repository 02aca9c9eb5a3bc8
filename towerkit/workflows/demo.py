"""`towerkit demo`: the whole chain on the embedded airport (Changi, WSSS 02L), in minutes, from nothing.

1. simulate the scenario grid of docs/CONVENTIONS.md section 6 (both WSSS cameras, B738, 30 fps; box level, fast);
2. train a model on it with a short schedule of fixed epochs (not the paper's hours; no wall-clock cap acts on a
   normal machine, so the result does not depend on how loaded the machine is);
3. evaluate it on the test scenarios (`towerkit.workflows.evaluate_runs`: Table II, baselines, Cramer-Rao bound) and
   write the report directory;
4. build the airport's bundle (ONNX, checked against torch) and verify it;
5. check the bundle against the evaluated torch model on every test frame-set (what is deployed is what was scored);
6. render a short two-camera clip of a test approach and run the bundle on it (the live runtime with the `contrast`
   detector, no torch), writing tracks.csv and the annotated video; run it again with the oracle detector on the
   clip's truth (the box-level noise model the model learnt from); score both against the clip's truth per distance
   bin on the frame-sets both located, which separates the detector's share of the error from the model's.

Layout of OUT: data/, run/, report/ (report.md, metrics.json, figures), <ICAO>-<RWY>.tkb, clip/ (one mp4 per
camera, truth.csv, tracks.csv, tracks-oracle.csv, annotated.mp4). Every step overwrites its outputs, so a second run starts clean.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.errors import DataError

#: (step name, step index, number of steps) before each step starts.
StepCallback = Callable[[str, int, int], None]
#: (what, done, total) during the evaluation and rendering steps.
ProgressCallback = Callable[[str, int, int], None]
STEPS = ("simulate", "train", "evaluate", "bundle", "bundle vs torch", "render clip", "run bundle on clip")
#: The paper protocol's cameras (docs/ARCHITECTURE.md: wsss-cam3 is the later add-camera example).
PAPER_CAMERAS = ("wsss-cam1", "wsss-cam2")


class DemoConfig(BaseModel):
    """What the demo does; the defaults finish in well under 10 minutes on two cores."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    airport: str = "WSSS"
    runway: str = "02L"
    #: Camera ids to use; None = every camera watching the runway.
    cameras: tuple[str, ...] | None = PAPER_CAMERAS
    scenarios: Annotated[int, Field(ge=10, le=100)] = 25  # the grid holds test scenarios from 10 on
    seed: Annotated[int, Field(ge=0)] = 0
    #: The schedule by epochs (calibration, estimator, finetune), each with early stopping on validation frames:
    #: about 2.5 min of training on an idle 2-core machine.
    calibration_epochs: Annotated[int, Field(ge=1, le=100)] = 4
    estimator_epochs: Annotated[int, Field(ge=1, le=200)] = 10
    finetune_epochs: Annotated[int, Field(ge=0, le=50)] = 2
    #: A safety net only (a run that hits it says so in the run's phases): the epochs, not the clock, end training.
    max_train_minutes: Annotated[float, Field(gt=0.0, le=600.0)] = 60.0
    samples_per_epoch: Annotated[int, Field(gt=0)] = 30_000
    threads: Annotated[int, Field(ge=1, le=64)] = 2
    #: The clip starts where the test approach is this far from touchdown and lasts clip_seconds.
    clip_start_nm: Annotated[float, Field(gt=0.5, le=10.0)] = 5.0
    clip_seconds: Annotated[float, Field(gt=0.0, le=120.0)] = 8.0
    detector: str = "contrast"


@dataclass(frozen=True)
class ClipScore:
    """How the runtime did on the rendered clip (horizontal error against the renderer's truth)."""

    frames: int
    located: int
    two_cameras: int
    median_error_m: float | None
    p95_error_m: float | None
    frame_sets_per_s: float
    median_latency_ms: float | None


@dataclass(frozen=True)
class DemoResult:
    out_dir: Path
    data_dir: Path
    run_dir: Path
    report_dir: Path
    bundle: Path
    clip_dir: Path
    tracks: Path
    annotated: Path
    report: Any  # towerkit.evaluate.result.EvaluationReport
    bundle_gap_m: float
    clip: ClipScore  # the bundle's detector on the rendered clip
    clip_oracle: ClipScore  # the oracle (truth through the box-level noise model) on the same clip
    #: Both detectors per distance bin on the frame-sets both located (`clip_bins`).
    clip_bins: tuple["ClipBin", ...] = ()
    seconds: dict[str, float] = field(default_factory=dict)
    dropped: dict[str, str] = field(default_factory=dict)


def demo_training(config: DemoConfig) -> Any:
    """The short schedule: the benchmark's phases with a fixed number of fixed-size epochs (early stopping on);
    `max_train_minutes` is only a safety net, so two runs on one seed train the same model however loaded the
    machine is."""
    from towerkit.train.config import PhaseConfig, TrainConfig

    return TrainConfig(
        seed=config.seed, threads=config.threads, samples_per_epoch=config.samples_per_epoch, val_scenarios=2,
        calibration=PhaseConfig(epochs=config.calibration_epochs, lr=2e-3, patience=3),
        estimator=PhaseConfig(epochs=config.estimator_epochs, lr=1e-3, patience=5),
        finetune=PhaseConfig(epochs=config.finetune_epochs, lr=2e-4, warmup_epochs=0.0, patience=2),
        max_minutes=config.max_train_minutes,
    )


def run_demo(
    out_dir: Path | str,
    config: DemoConfig = DemoConfig(),
    registry: Any = None,
    step: StepCallback | None = None,
    train_reporter: Callable[[], Any] | None = None,
    notify: Callable[[str], None] = print,
    progress: ProgressCallback | None = None,
) -> DemoResult:
    """Run the demo into `out_dir` (module docstring); `train_reporter()` makes a towerkit.train Reporter context
    manager for the training step; `notify` receives the runtime's warnings; `progress` the evaluation's and the
    renderer's (what, done, total)."""
    from towerkit.descriptors import Registry

    registry = registry or Registry.default()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    airport = registry.airport(config.airport)
    if config.cameras is None:
        cameras = registry.cameras_at(config.airport, config.runway)
    else:
        cameras = [registry.camera(c) for c in sorted(config.cameras)]
    if len(cameras) < 2:
        raise DataError(f"the demo needs two cameras watching {config.airport} {config.runway} (found {len(cameras)})")

    def begin(i: int) -> float:
        if step is not None:
            step(STEPS[i], i, len(STEPS))
        return time.perf_counter()

    started = begin(0)
    data_dir = _simulate(out / "data", airport, cameras, config)
    seconds["simulate"] = time.perf_counter() - started

    started = begin(1)
    run_dir = _train(data_dir, out / "run", registry, config, train_reporter)
    seconds["train"] = time.perf_counter() - started

    started = begin(2)
    from towerkit.evaluate.suite import SuiteOptions
    from towerkit.workflows.evaluate_runs import REFERENCE, evaluate_runs

    options = SuiteOptions(camera_missing=True, miscalibration_deg=(), noise_factor=None)
    output = evaluate_runs({REFERENCE: run_dir}, data_dir, out / "report", options, registry,
                           title="towerkit demo (short training; not the paper's protocol)",
                           notes=(f"demo: {config.scenarios} scenarios, {config.calibration_epochs} + {config.estimator_epochs} + "
                                  f"{config.finetune_epochs} epochs x {config.samples_per_epoch} frame-sets",),
                           progress=progress)
    seconds["evaluate"] = time.perf_counter() - started

    started = begin(3)
    from towerkit.bundle import verify_bundle
    from towerkit.export import build_bundle
    from towerkit.detect.spec import DetectorSpec

    bundle_path = build_bundle(run_dir, out / f"{airport.icao}-{config.runway}.tkb", DetectorSpec(backend=config.detector),
                               registry.root, overwrite=True).path
    report = verify_bundle(bundle_path)
    if not report.ok:
        raise DataError(f"{bundle_path}: {report.first_failure.name}: {report.first_failure.detail}")
    seconds["bundle"] = time.perf_counter() - started

    started = begin(4)
    gap_m = bundle_vs_torch(bundle_path, output, REFERENCE)
    seconds["bundle vs torch"] = time.perf_counter() - started

    started = begin(5)
    clip_dir, videos, truth_csv = _render_clip(out / "clip", data_dir, airport, cameras, config, progress)
    seconds["render clip"] = time.perf_counter() - started

    started = begin(6)
    tracks, annotated = clip_dir / "tracks.csv", clip_dir / "annotated.mp4"
    clip, clip_oracle, dropped, bins = _run_clip(bundle_path, videos, truth_csv, tracks, annotated, notify, config.seed)
    seconds["run bundle on clip"] = time.perf_counter() - started
    return DemoResult(out, data_dir, run_dir, out / "report", bundle_path, clip_dir, tracks, annotated, output.report,
                      gap_m, clip, clip_oracle, bins, seconds, dropped)


def _simulate(data_dir: Path, airport: Any, cameras: list[Any], config: DemoConfig) -> Path:
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset

    generate_dataset(airport, config.runway, cameras, DatasetConfig(n_scenarios=config.scenarios, seed=config.seed), data_dir)
    return data_dir


def _train(data_dir: Path, run_dir: Path, registry: Any, config: DemoConfig, reporter_factory: Any) -> Path:
    from towerkit.data import load_dataset
    from towerkit.train import resolve_airport, train
    from towerkit.train.resolve import dataset_cameras

    dataset = load_dataset(data_dir)
    airport, runway = resolve_airport(dataset, registry)
    schedule = demo_training(config)
    descriptors = dataset_cameras(dataset, registry)
    if reporter_factory is None:
        train(dataset, airport, runway, run_dir, schedule, descriptors=descriptors)
    else:
        with reporter_factory() as reporter:
            train(dataset, airport, runway, run_dir, schedule, reporter=reporter, descriptors=descriptors)
    return run_dir


def bundle_vs_torch(bundle_path: Path, output: Any, method: str) -> float:
    """Largest horizontal distance (m) between the bundle's (onnxruntime) and the evaluated torch model's positions
    over every test frame-set of the evaluation (both in runway metres, as the positioners give them)."""
    from towerkit.bundle import open_bundle
    from towerkit.evaluate.suite import predict_eval_set

    bundle = open_bundle(bundle_path)
    onnx_m = predict_eval_set(bundle.positioner(threads=2), output.samples).runway_m
    torch_m = output.nominal[method].pred_runway_m
    ok = np.isfinite(onnx_m).all(axis=1) & np.isfinite(torch_m).all(axis=1)
    distance = np.hypot(onnx_m[ok, 0] - torch_m[ok, 0], onnx_m[ok, 1] - torch_m[ok, 1])
    return float(np.max(distance, initial=0.0))


def _render_clip(clip_dir: Path, data_dir: Path, airport: Any, cameras: list[Any], config: DemoConfig,
                 progress: ProgressCallback | None = None) -> tuple[Path, dict[str, Path], Path]:
    """Render clip_seconds of the first test approach from clip_start_nm, for every camera."""
    from towerkit.camera import CameraModel
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.data import load_dataset
    from towerkit.sim.observation.dataset import stored_trajectory
    from towerkit.sim.rendering.render import render_scenario

    dataset = load_dataset(data_dir)
    tests = dataset.scenarios[dataset.scenarios["split"] == "test"]
    row = tests.iloc[0] if len(tests) else dataset.scenarios.iloc[0]
    trajectory = stored_trajectory(dataset, str(row["scenario_id"]))
    start = int(np.argmin(np.abs(trajectory.dtt_nm - config.clip_start_nm)))
    frames = int(round(config.clip_seconds * cameras[0].fps))
    clip = trajectory.slice(start, start + frames)
    models = [CameraModel.from_descriptor(c, airport) for c in cameras]
    result = render_scenario(clip, models, aircraft_type(dataset.aircraft_of(str(row["scenario_id"]))), str(row["time_of_day"]),
                             clip_dir, seed=int(row["seed"]),
                             progress=None if progress is None else (lambda done, total: progress("render frames", done, total)))
    return clip_dir, dict(result.videos), result.truth_csv


def _run_clip(bundle_path: Path, videos: dict[str, Path], truth_csv: Path, tracks: Path, annotated: Path,
              notify: Callable[[str], None], seed: int) -> tuple[ClipScore, ClipScore, dict[str, str], tuple["ClipBin", ...]]:
    """Run the bundle on the clip twice: with its own detector (writing tracks.csv and the annotated video), and
    with the oracle on the clip's truth (the box-level noise model the model was trained on), so the summary
    separates what the detector costs from what the model does."""
    import pandas as pd

    from towerkit.bundle import open_bundle
    from towerkit.detect.backends.oracle import oracle_spec
    from towerkit.runtime import RuntimeConfig, open_sink, run_video

    bundle = open_bundle(bundle_path)
    truth_table = pd.read_csv(truth_csv).drop_duplicates("frame").set_index("frame")
    truth = {int(f): (float(r.lat_deg), float(r.lon_deg), float(r.h_ell_m)) for f, r in truth_table.iterrows()}
    rows: list[Any] = []
    summary = run_video(bundle, videos, [open_sink(tracks, bundle.manifest.output.with_height)], RuntimeConfig(),
                        notify, annotated, rows.append, truth)
    oracle = oracle_spec(seed, truth_csv={c: truth_csv for c in videos})
    oracle_rows: list[Any] = []
    oracle_summary = run_video(bundle, videos, [open_sink(tracks.with_name("tracks-oracle.csv"), bundle.manifest.output.with_height)],
                               RuntimeConfig(detector=oracle), notify, None, oracle_rows.append)
    dtt = {int(f): float(r.dtt_nm) for f, r in truth_table.iterrows()}
    return (_score(rows, truth, summary), _score(oracle_rows, truth, oracle_summary), dict(summary.dropped),
            clip_bins(rows, oracle_rows, truth, dtt))


@dataclass(frozen=True)
class ClipBin:
    """One distance bin of the clip: the bundle's detector and the oracle on the same frame-sets (both located),
    horizontal error of the positions `towerkit run` outputs (m)."""

    label: str
    n: int
    detector_mean_m: float
    detector_median_m: float
    oracle_mean_m: float
    oracle_median_m: float


def _errors(rows: list[Any], truth: dict[int, tuple[float, float, float]]) -> dict[int, float]:
    from towerkit.geo import geodesic_inverse

    located = [r for r in rows if r.located and r.frame in truth]
    if not located:
        return {}
    _, errors = geodesic_inverse(np.array([truth[r.frame][0] for r in located]),
                                 np.array([truth[r.frame][1] for r in located]),
                                 np.array([r.lat_deg for r in located]), np.array([r.lon_deg for r in located]))
    return {r.frame: float(e) for r, e in zip(located, np.atleast_1d(errors))}


def clip_bins(rows: list[Any], oracle_rows: list[Any], truth: dict[int, tuple[float, float, float]],
              dtt_nm: dict[int, float]) -> tuple[ClipBin, ...]:
    """Per distance bin (true distance to touchdown), the detector's and the oracle's errors on the frame-sets both
    located: the same frames, so the difference is what the detector's boxes cost."""
    from towerkit.geo.bins import BIN_EDGES_NM, bin_labels, bin_title, distance_bin_index

    ours, oracle = _errors(rows, truth), _errors(oracle_rows, truth)
    frames = sorted(set(ours) & set(oracle))
    if not frames:
        return ()
    index = distance_bin_index(np.array([dtt_nm[f] for f in frames]), BIN_EDGES_NM)
    a, b = np.array([ours[f] for f in frames]), np.array([oracle[f] for f in frames])
    out = []
    for k, label in enumerate(bin_labels(BIN_EDGES_NM)):
        rows_k = index == k
        if rows_k.any():
            out.append(ClipBin(bin_title(label), int(rows_k.sum()), float(a[rows_k].mean()), float(np.median(a[rows_k])),
                               float(b[rows_k].mean()), float(np.median(b[rows_k]))))
    return tuple(out)


def gap_line(bins: tuple[ClipBin, ...], detector: str) -> str:
    """One line saying what the gap between the detector and the oracle means, from the clip's bins."""
    if not bins:
        return f"no frame-set was located by both the {detector} detector and the oracle: no gap to read"
    worst = max(bins, key=lambda b: b.detector_mean_m - b.oracle_mean_m)
    gap = worst.detector_mean_m - worst.oracle_mean_m
    return (f"gap: same model, same frames; the oracle feeds it the true boxes through the noise model it was trained "
            f"on, so the {gap:+.0f} m at {worst.label} ({worst.detector_mean_m:.0f} vs {worst.oracle_mean_m:.0f} m) is "
            f"what the {detector} detector's boxes cost (their size bias reads as range, docs/RENDER.md), not the "
            f"estimator's own error")


def _score(rows: list[Any], truth: dict[int, tuple[float, float, float]], summary: Any) -> ClipScore:
    from towerkit.geo import geodesic_inverse

    located = [r for r in rows if r.located and r.frame in truth]
    errors = np.array([])
    if located:
        _, errors = geodesic_inverse(np.array([truth[r.frame][0] for r in located]),
                                     np.array([truth[r.frame][1] for r in located]),
                                     np.array([r.lat_deg for r in located]), np.array([r.lon_deg for r in located]))
    return ClipScore(
        frames=summary.frames, located=len(located), two_cameras=sum(len(r.cameras) >= 2 for r in rows),
        median_error_m=float(np.median(errors)) if errors.size else None,
        p95_error_m=float(np.percentile(errors, 95)) if errors.size else None,
        frame_sets_per_s=summary.frame_sets_per_s, median_latency_ms=summary.stages.get("latency", {}).get("median_ms"),
    )


def table_ii_rows(report: Any, method: str) -> list[dict[str, Any]]:
    """Table II of `method` per distance bin, with the paper's row, the multi-view baseline and the bound beside it:
    [{bin, n, lat, lon, along, cross, euclidean, paper_euclidean, baseline_euclidean, bound_rms}] (strings)."""
    from towerkit.evaluate.paper import paper_row
    from towerkit.evaluate.stats import BIN_EDGES_NM, bin_title
    from towerkit.evaluate.suite import GEOMETRIC

    ours = report.method(method)
    baseline = report.method(GEOMETRIC)
    bound = {b.label: b for b in report.bound}
    rows = []
    for edge in BIN_EDGES_NM[1:]:
        group = ours.bin(edge) if ours is not None else None
        paper = paper_row(edge)
        base = baseline.bin(edge) if baseline is not None else None
        bound_bin = bound.get(group.label) if group is not None else None

        def mps(summary: Any) -> str:
            return "-" if summary is None or summary.n == 0 else summary.mean_pm_std(1)

        rows.append({
            "bin": bin_title(edge), "n": str(group.n if group else 0),
            "lat": mps(group.lat_1e5deg if group else None), "lon": mps(group.lon_1e5deg if group else None),
            "along": mps(group.along_abs_m if group else None), "cross": mps(group.cross_abs_m if group else None),
            "euclidean": mps(group.euclidean_m if group else None),
            "paper_euclidean": f"{paper.euclidean_m[0]:g} ± {paper.euclidean_m[1]:g}" if paper else "-",
            "baseline_euclidean": mps(base.euclidean_m if base else None),
            "bound_rms": "-" if bound_bin is None or bound_bin.horizontal_rms_m is None else f"{bound_bin.horizontal_rms_m:.1f}",
        })
    return rows
