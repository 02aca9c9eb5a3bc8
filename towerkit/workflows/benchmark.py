"""`towerkit benchmark paper`: the whole protocol of DESIGN.md section 6 with one command.

1. simulate the paper dataset (WSSS 02L, both WSSS cameras, B738, 30 fps, 25 scenarios = 5 times of day x 5 starts,
   20 train / 5 test, the default detector noise model, fixed seed);
2. train the paper model on both cameras (towerkit.train, validation on held-out train scenarios);
3. train the one-view model on one camera's boxes (the paper's one- versus two-view comparison);
4. evaluate on the test scenarios: Table II with the paper beside it, the geometric and monocular baselines, the
   per-frame Cramer-Rao bound, robustness (a camera missing, miscalibrated descriptors, detector noise x2);
5. write the report directory (report.md, metrics.json, PNG figures, predictions.csv).

Layout of OUT: data/ (the dataset), runs/learned/ and runs/one-view-<camera>/ (run directories), then the report
files at the top. Training runs use a fixed number of epochs and samples per epoch so that the same command gives
the same table; `max_minutes` is only a safety net (a run that hits it says so in the report).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from towerkit.descriptors import Registry
from towerkit.evaluate.suite import Progress, SuiteOptions, SuiteOutput
from towerkit.workflows.evaluate_runs import REFERENCE, evaluate_runs
from towerkit.sim.observation.dataset import DatasetConfig
from towerkit.train.config import PhaseConfig, TrainConfig

#: Stage callback: (stage description, stages done, stages in all).
StageProgress = Callable[[str, int, int], None]

#: The measured default schedule (towerkit.train.config.TrainConfig: 20 calibration + 80 estimator epochs x 50k
#: frame-sets, ~12 min on this machine, docs/TRAINING.md); the 30 min wall-clock cap (which keeps the whole benchmark
#: under 45 min) only matters on a loaded machine, and the report then says which phases it cut short.
PAPER_TRAINING = TrainConfig(max_minutes=30.0)
#: The one-view model: 22 epochs x 30k = 0.66M samples (~3 min), capped at 8 min.
ONE_VIEW_TRAINING = PAPER_TRAINING.model_copy(update={
    "samples_per_epoch": 30_000,
    "calibration": PhaseConfig(epochs=5, lr=2e-3, patience=3),
    "estimator": PhaseConfig(epochs=14, lr=1e-3, patience=5),
    "finetune": PhaseConfig(epochs=3, lr=2e-4, warmup_epochs=0.0, patience=2),
    "max_minutes": 8.0,
})
QUICK_TRAINING = TrainConfig(
    seed=0, val_scenarios=1, samples_per_epoch=12_000,
    calibration=PhaseConfig(epochs=2, lr=2e-3, patience=2),
    estimator=PhaseConfig(epochs=4, lr=1e-3, patience=3),
    finetune=PhaseConfig(epochs=1, lr=2e-4, warmup_epochs=0.0, patience=1),
    max_minutes=2.5,
)


class BenchmarkConfig(BaseModel):
    """Everything the paper benchmark does; `paper()` is the protocol, `quick()` a few-minute smoke version."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    airport: str = "WSSS"
    runway: str = "02L"
    #: The protocol's two cameras (DESIGN.md section 6); other cameras of the airport are not part of it.
    cameras: tuple[str, ...] = ("wsss-cam1", "wsss-cam2")
    dataset: DatasetConfig = DatasetConfig()
    training: TrainConfig = PAPER_TRAINING
    #: Cameras that each get a one-view model (empty: skip the one- versus two-view comparison).
    one_view_cameras: tuple[str, ...] = ("wsss-cam1",)
    one_view_training: TrainConfig = ONE_VIEW_TRAINING
    suite: SuiteOptions = SuiteOptions()
    quick: bool = False
    #: Reuse an existing dataset directory / trained run instead of simulating / training (same protocol checks).
    data_dir: Path | None = None
    model_dir: Path | None = None
    #: Reuse OUT/data and OUT/runs/* from an earlier run of the same command where they are complete (a manifest,
    #: a config.json): re-scores after a change to the evaluation without re-simulating or retraining.
    reuse: bool = False
    threads: Annotated[int, Field(ge=1, le=64)] = 2

    @classmethod
    def paper(cls, **overrides: Any) -> "BenchmarkConfig":
        return cls(**overrides)

    @classmethod
    def quick_config(cls, **overrides: Any) -> "BenchmarkConfig":
        """10 scenarios (5 train / 5 test), short training: minutes, for checking the whole chain works."""
        settings: dict[str, Any] = {
            "dataset": DatasetConfig(n_scenarios=10),
            "training": QUICK_TRAINING,
            "one_view_training": QUICK_TRAINING.model_copy(update={"max_minutes": 1.5}),
            "suite": SuiteOptions(miscalibration_deg=(0.5,)),
            "quick": True,
        }
        settings.update(overrides)
        return cls(**settings)


@dataclass(frozen=True)
class BenchmarkOutcome:
    out_dir: Path
    output: SuiteOutput
    seconds: dict[str, float]


def _train(data_dir: Path, cameras: tuple[str, ...] | None, out: Path, config: TrainConfig, registry: Registry,
           reporter: Any) -> Any:
    from towerkit.data import load_dataset
    from towerkit.train import resolve_airport, train
    from towerkit.train.resolve import dataset_cameras

    dataset = load_dataset(data_dir)
    if cameras is not None:
        dataset = dataset.select_cameras(cameras)
    airport, runway = resolve_airport(dataset, registry)
    return train(dataset, airport, runway, out, config, reporter=reporter,
                 descriptors=dataset_cameras(dataset, registry))


def run_paper_benchmark(
    out_dir: Path | str,
    config: BenchmarkConfig = BenchmarkConfig(),
    registry: Registry | None = None,
    stage: StageProgress | None = None,
    train_reporter: Callable[[], Any] | None = None,
    suite_progress: Progress | None = None,
) -> BenchmarkOutcome:
    """Run the protocol into `out_dir` (module docstring). `train_reporter()` makes a towerkit.train Reporter (a
    context manager) for each training run; `stage` reports the stages, `suite_progress` the evaluation steps."""
    from towerkit.sim.observation.dataset import generate_dataset

    registry = registry or Registry.default()
    out = Path(out_dir)
    seconds: dict[str, float] = {}
    stages = ["simulate", "train learned"] + [f"train one-view {c}" for c in config.one_view_cameras] + ["evaluate"]
    notes: list[str] = []

    def begin(i: int) -> float:
        if stage is not None:
            stage(stages[i], i, len(stages))
        return time.perf_counter()

    started = begin(0)
    data_dir = config.data_dir
    if data_dir is None and config.reuse and (out / "data" / "manifest.json").is_file():
        data_dir = out / "data"
        _check_reusable(data_dir, config)
        notes.append(f"dataset reused from {data_dir}")
    if data_dir is None:
        data_dir = out / "data"
        airport = registry.airport(config.airport)
        cameras = [registry.camera(c) for c in config.cameras]
        generate_dataset(airport, config.runway, cameras, config.dataset, data_dir)
    seconds["simulate"] = time.perf_counter() - started

    models: dict[str, Path] = {}
    started = begin(1)
    if config.model_dir is not None:
        models[REFERENCE] = Path(config.model_dir)
    elif config.reuse and (out / "runs" / "learned" / "config.json").is_file():
        models[REFERENCE] = out / "runs" / "learned"
    else:
        models[REFERENCE] = out / "runs" / "learned"
        _run_training(data_dir, None, models[REFERENCE], config.training, registry, train_reporter, config.threads)
    notes += run_notes(REFERENCE, models[REFERENCE])
    seconds["train learned"] = time.perf_counter() - started
    for i, camera_id in enumerate(config.one_view_cameras, start=2):
        started = begin(i)
        name = f"learned one-view ({camera_id} only)"
        models[name] = out / "runs" / f"one-view-{camera_id}"
        if not (config.reuse and (models[name] / "config.json").is_file()):
            _run_training(data_dir, (camera_id,), models[name], config.one_view_training, registry, train_reporter,
                          config.threads)
        notes += run_notes(name, models[name])
        seconds[f"train one-view {camera_id}"] = time.perf_counter() - started
    started = begin(len(stages) - 1)
    title = "towerkit paper benchmark" + (" (--quick: reduced protocol, not the paper's numbers)" if config.quick else "")
    output = evaluate_runs(models, data_dir, out, config.suite, registry, suite_progress, title, notes)
    seconds["evaluate"] = time.perf_counter() - started
    if stage is not None:
        stage("done", len(stages), len(stages))
    return BenchmarkOutcome(out, output, seconds)


def _check_reusable(data_dir: Path, config: BenchmarkConfig) -> None:
    """--reuse only reuses a dataset of the same protocol (scenario count, seed, cameras)."""
    import json

    from towerkit.errors import DataError

    manifest = json.loads((data_dir / "manifest.json").read_text(encoding="utf-8"))
    found = (manifest.get("n_scenarios"), manifest.get("seed"), tuple(sorted(c["id"] for c in manifest.get("cameras", []))))
    wanted = (config.dataset.n_scenarios, config.dataset.seed, tuple(sorted(config.cameras)))
    if found != wanted:
        raise DataError(
            f"{data_dir / 'manifest.json'}: holds {found[0]} scenarios, seed {found[1]}, cameras {list(found[2])}; this "
            f"benchmark needs {wanted[0]}, seed {wanted[1]}, cameras {list(wanted[2])} (drop --reuse or use another --out)"
        )


def _run_training(data_dir: Path, cameras: tuple[str, ...] | None, out: Path, config: TrainConfig, registry: Registry,
                  reporter_factory: Callable[[], Any] | None, threads: int) -> Any:
    config = config.model_copy(update={"threads": threads})
    if reporter_factory is None:
        return _train(data_dir, cameras, out, config, registry, None)
    with reporter_factory() as reporter:
        return _train(data_dir, cameras, out, config, registry, reporter)


def run_notes(name: str, run_dir: Path) -> list[str]:
    """One report line per run from its config.json: epochs per phase, why each stopped (a 'time budget' stop means
    the wall-clock safety net cut it short on a loaded machine), and minutes."""
    from towerkit.train import read_config

    config = read_config(run_dir)
    phases = config.metrics.get("phases", [])
    text = "; ".join(
        f"{p['name']} {p['epochs_run']} epochs (best {p['best_epoch']}, {p['stopped']})" for p in phases
    )
    minutes = sum(float(p.get("seconds", 0.0)) for p in phases) / 60.0
    planned = config.training
    plan = ", ".join(f"{k} {planned[k]['epochs']}" for k in ("calibration", "estimator", "finetune") if k in planned)
    return [f"training of '{name}' ({run_dir}): {text or 'no phases recorded'}; {minutes:.1f} min"
            + (f" (planned epochs: {plan}; {planned.get('samples_per_epoch')} samples per epoch)" if plan else "")]
