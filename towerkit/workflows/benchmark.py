"""`towerkit benchmark paper`: the whole protocol of docs/CONVENTIONS.md section 6 with one command.

1. simulate the paper dataset (WSSS 02L, both WSSS cameras, B738, 30 fps, 25 scenarios = 5 times of day x 5 starts,
   20 train (17 train + 3 validation) / 5 test, the default detector noise model) on the master seed `MASTER_SEED`,
   on which no choice was ever made (the defaults were chosen on `DEVELOPMENT_SEED`);
2. train the paper model on both cameras (towerkit.train, validation on held-out train scenarios);
3. train the one-view model on one camera's boxes and the two-view model with the same short schedule (one- versus
   two-view at equal budget);
4. robustness conditions that need training (towerkit.workflows.robustness): models trained on data simulated from
   wrong descriptors; a camera bumped after deployment and its recovery by `camera add`;
5. evaluate on the test scenarios: Table II with the paper beside it, the geometric and monocular baselines, the
   per-frame Cramer-Rao bound, robustness, approach-bootstrap intervals; refuse a reused run that saw a test scenario;
6. out of distribution (towerkit.workflows.ood): the test scenarios re-flown off the nominal approach (offsets,
   wind, speed, approach family), the trained runs against the geometric baselines;
7. box-scale sensitivity (towerkit.workflows.box_scale): the test boxes scaled by a few per cent in width and in
   height, the reference run and the geometric baseline, before and after a per-camera correction fitted through the
   frozen reference model on one validation approach (no training, so `--reuse` re-scores it);
8. video (towerkit.workflows.video): the test approaches rendered for both cameras at 30 fps, the detector of
   `towerkit run` on the frames, the reference model and the track filter on its boxes, the oracle on the same
   frames, and the detector's box errors: the video Table II beside the box-level one (no training; rendered and
   detected streams are cached by content hash, so `--reuse` re-scores without re-rendering);
9. write the report directory (report.md, metrics.json, PNG figures, predictions.csv).

Layout of OUT: data/ (the dataset), runs/learned/, runs/one-view-<camera>/, runs/two-view-short/ (run directories),
robustness/ (its datasets and runs), ood/<condition>/ (the re-flown test scenarios), video/ (the stream cache), then
the report files at the top. Training runs use a fixed number of epochs
and samples per epoch so that the same command gives the same table; `max_minutes` is only a safety net (a run that
hits it says so in the report).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from towerkit.descriptors import Registry
from towerkit.evaluate.ood import QUICK_CONDITIONS
from towerkit.evaluate.suite import Progress, SuiteOptions, SuiteOutput
from towerkit.workflows.evaluate_runs import REFERENCE, evaluate_runs, write_output
from towerkit.workflows.fleet import FleetConfig
from towerkit.evaluate.box_scale_fit import BoxScaleFitConfig
from towerkit.workflows.box_scale import BoxScaleConfig
from towerkit.workflows.ood import OodConfig
from towerkit.workflows.robustness import SHORT_TWO_VIEW, RobustnessConfig
from towerkit.workflows.video import VideoConfig
from towerkit.sim.observation.dataset import DatasetConfig
from towerkit.train.config import AddCameraConfig, PhaseConfig, TrainConfig


#: The row of the paper's own network (no geometric anchor), trained beside the default estimator.
PAPER_ARCHITECTURE = "learned, paper architecture (--anchor none)"

#: The development seed: every default (training schedules, the virtual-camera augmentation, camera dropout, the
#: add-camera usable-range rule, the track filter) was chosen on datasets of this seed (docs/TRAINING.md). The quick
#: smoke benchmark and the tests use it; the benchmark's tables do not.
DEVELOPMENT_SEED = 0
#: The benchmark's master seed (its scenarios, their detector noise, the validation split and the weight init):
#: drawn for issue 11 (2026-12-16) and never used for any choice. The README's tables are this seed.
MASTER_SEED = 20261216

ROBUSTNESS_STAGE = "robustness: simulate and train"
FLEET_STAGE = "mixed fleet: simulate, train, score"
BOX_SCALE_STAGE = "box scale"
VIDEO_STAGE = "video: render, detect, score"

#: Stage callback: (stage description, stages done, stages in all).
StageProgress = Callable[[str, int, int], None]

#: The measured default schedule (towerkit.train.config.TrainConfig: 20 calibration + 60 estimator epochs x 50k
#: frame-sets, docs/TRAINING.md "Training in minutes"); the 30 min wall-clock cap (which keeps the whole benchmark
#: under 45 min) only matters on a loaded machine, and the report then says which phases it cut short.
PAPER_TRAINING = TrainConfig(seed=MASTER_SEED, max_minutes=30.0)
#: The short schedule: 22 epochs x 30k = 0.66M frame-sets, capped at 12 min; 6.1x fewer frame-sets than the
#: default's 20 + 60 epochs x 50k. The one-view model, the two-view model of the same budget (the one- versus two-view
#: comparison at equal training) and the models trained on miscalibrated descriptors use it.
SHORT_TRAINING = PAPER_TRAINING.model_copy(update={
    "samples_per_epoch": 30_000,
    "calibration": PhaseConfig(epochs=5, lr=2e-3, patience=3),
    "estimator": PhaseConfig(epochs=14, lr=1e-3, patience=5),
    "finetune": PhaseConfig(epochs=3, lr=2e-4, warmup_epochs=0.0, patience=2),
    "max_minutes": 12.0,
})
ONE_VIEW_TRAINING = SHORT_TRAINING
QUICK_TRAINING = TrainConfig(
    seed=DEVELOPMENT_SEED, val_scenarios=1, samples_per_epoch=12_000,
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
    #: The protocol's two cameras (docs/CONVENTIONS.md section 6); other cameras of the airport are not part of it.
    cameras: tuple[str, ...] = ("wsss-cam1", "wsss-cam2")
    dataset: DatasetConfig = DatasetConfig(seed=MASTER_SEED)
    training: TrainConfig = PAPER_TRAINING
    #: Cameras that each get a one-view model (empty: skip the one- versus two-view comparison).
    one_view_cameras: tuple[str, ...] = ("wsss-cam1",)
    one_view_training: TrainConfig = ONE_VIEW_TRAINING
    #: Also train the two-view model with the one-view model's schedule (one- versus two-view at equal budget).
    same_budget_two_view: bool = True
    #: Also train the paper's own network (NetworkConfig(anchor="none")) with the reference schedule: the paper's
    #: method keeps its row beside the default anchored estimator (issue 17), in Table II and out of distribution.
    paper_architecture: bool = True
    #: Conditions that need retraining or re-simulation (None: skip): descriptor errors seen through the training
    #: data, a camera bumped after deployment and its recovery by `camera add` (towerkit.workflows.robustness).
    robustness: RobustnessConfig | None = RobustnessConfig(
        training=SHORT_TRAINING, add_camera=AddCameraConfig(seed=MASTER_SEED, max_minutes=12.0))
    suite: SuiteOptions = SuiteOptions()
    #: The out-of-distribution stage (None: skip): the test scenarios re-flown under each condition.
    ood: OodConfig | None = OodConfig(runs=(PAPER_ARCHITECTURE,))
    #: The mixed-fleet stage (None: skip): a model trained on the fleet mix with the short schedule, and Table II per
    #: type with and without the type input (towerkit.workflows.fleet).
    fleet: FleetConfig | None = FleetConfig(training=SHORT_TRAINING)
    #: The box-scale sensitivity stage (None: skip): test boxes scaled in width / height, and the per-camera
    #: correction fitted on a validation approach (towerkit.workflows.box_scale); no training.
    box_scale: BoxScaleConfig | None = BoxScaleConfig()
    #: The video stage (None: skip): the video Table II from rendered frames and the detector of `towerkit run`
    #: (towerkit.workflows.video); no training.
    video: VideoConfig | None = VideoConfig()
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
    def development_seed_overrides(cls, quick: bool = False) -> dict[str, Any]:
        """Settings that run the protocol on DEVELOPMENT_SEED (datasets and training) instead of the master seed."""
        base = cls.quick_config() if quick else cls()
        seed = DEVELOPMENT_SEED
        out: dict[str, Any] = {
            "dataset": base.dataset.model_copy(update={"seed": seed}),
            "training": base.training.model_copy(update={"seed": seed}),
            "one_view_training": base.one_view_training.model_copy(update={"seed": seed}),
        }
        if base.robustness is not None:
            out["robustness"] = base.robustness.model_copy(update={
                "training": base.robustness.training.model_copy(update={"seed": seed}),
                "add_camera": base.robustness.add_camera.model_copy(update={"seed": seed})})
        if base.fleet is not None:
            out["fleet"] = base.fleet.model_copy(update={"training": base.fleet.training.model_copy(update={"seed": seed})})
        return out

    @classmethod
    def quick_config(cls, **overrides: Any) -> "BenchmarkConfig":
        """10 scenarios (5 train / 5 test), short training: minutes, for checking the whole chain works."""
        settings: dict[str, Any] = {
            "dataset": DatasetConfig(n_scenarios=10, seed=DEVELOPMENT_SEED),
            "training": QUICK_TRAINING,
            "one_view_training": QUICK_TRAINING.model_copy(update={"max_minutes": 1.5}),
            "suite": SuiteOptions(miscalibration_deg=(0.5,)),
            "same_budget_two_view": False,
            "paper_architecture": False,
            "robustness": None,
            "ood": OodConfig(conditions=QUICK_CONDITIONS),
            "fleet": None,
            "box_scale": BoxScaleConfig(factors=(0.95, 1.05), axes=("width",), fit=BoxScaleFitConfig(min_frames=20)),
            "video": VideoConfig(start_nm=5.0, max_seconds=4.0),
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
           reporter: Any, network: Any = None) -> Any:
    from towerkit.data import load_dataset
    from towerkit.train import resolve_airport, train
    from towerkit.train.resolve import dataset_cameras

    dataset = load_dataset(data_dir)
    if cameras is not None:
        dataset = dataset.select_cameras(cameras)
    airport, runway = resolve_airport(dataset, registry)
    from towerkit.model import NetworkConfig

    return train(dataset, airport, runway, out, config, network or NetworkConfig(), reporter=reporter,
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
    stages = ["simulate", "train learned"] + (["train paper architecture"] if config.paper_architecture else [])
    stages += [f"train one-view {c}" for c in config.one_view_cameras]
    stages += ["train two-view (short schedule)"] if config.same_budget_two_view else []
    stages += [ROBUSTNESS_STAGE] if config.robustness is not None else []
    stages += ["evaluate"]
    stages += ["out of distribution"] if config.ood is not None else []
    stages += [FLEET_STAGE] if config.fleet is not None else []
    stages += [BOX_SCALE_STAGE] if config.box_scale is not None else []
    stages += [VIDEO_STAGE] if config.video is not None else []
    notes: list[str] = [protocol_note(config.dataset.seed)]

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
        from towerkit.data import load_dataset
        from towerkit.workflows.evaluate_runs import refuse_seen_scenarios

        # before any training: a reused run must not have seen the dataset's test scenarios
        refuse_seen_scenarios({REFERENCE: Path(config.model_dir)}, load_dataset(data_dir).scenarios, data_dir)
        models[REFERENCE] = Path(config.model_dir)
    elif config.reuse and (out / "runs" / "learned" / "config.json").is_file():
        models[REFERENCE] = out / "runs" / "learned"
    else:
        models[REFERENCE] = out / "runs" / "learned"
        _run_training(data_dir, None, models[REFERENCE], config.training, registry, train_reporter, config.threads)
    notes += run_notes(REFERENCE, models[REFERENCE])
    seconds["train learned"] = time.perf_counter() - started
    if config.paper_architecture:
        from towerkit.model import NetworkConfig

        started = begin(stages.index("train paper architecture"))
        models[PAPER_ARCHITECTURE] = out / "runs" / "paper-architecture"
        if not (config.reuse and (models[PAPER_ARCHITECTURE] / "config.json").is_file()):
            _run_training(data_dir, None, models[PAPER_ARCHITECTURE], config.training, registry, train_reporter,
                          config.threads, NetworkConfig(anchor="none"))
        notes += run_notes(PAPER_ARCHITECTURE, models[PAPER_ARCHITECTURE])
        seconds["train paper architecture"] = time.perf_counter() - started
    extra_runs = [(f"learned one-view ({c} only)", f"one-view-{c}", (c,)) for c in config.one_view_cameras]
    if config.same_budget_two_view:
        extra_runs.append((SHORT_TWO_VIEW, "two-view-short", None))
    for name, folder, cameras in extra_runs:
        stage_name = f"train one-view {cameras[0]}" if cameras else "train two-view (short schedule)"
        started = begin(stages.index(stage_name))
        models[name] = out / "runs" / folder
        if not (config.reuse and (models[name] / "config.json").is_file()):
            _run_training(data_dir, cameras, models[name], config.one_view_training, registry, train_reporter,
                          config.threads)
        notes += run_notes(name, models[name])
        seconds[stage_name] = time.perf_counter() - started
    hook, trained = None, dict(models)
    if config.robustness is not None:
        started = begin(stages.index(ROBUSTNESS_STAGE))
        hook, more = _robustness(out, data_dir, models[REFERENCE], config, registry, train_reporter)
        trained.update(more)
        seconds[ROBUSTNESS_STAGE] = time.perf_counter() - started
    started = begin(stages.index("evaluate"))
    title = "towerkit paper benchmark" + (" (--quick: reduced protocol, not the paper's numbers)" if config.quick else "")
    fields = {"protocol": protocol_record(config), "runs": {name: run_budget(run) for name, run in trained.items()}}
    output = evaluate_runs(models, data_dir, None, config.suite, registry, suite_progress, title, notes, hook, fields)
    seconds["evaluate"] = time.perf_counter() - started
    if config.ood is not None:
        from towerkit.workflows.ood import run_ood, with_ood

        started = begin(stages.index("out of distribution"))
        ood = config.ood.model_copy(update={"reuse": config.ood.reuse or config.reuse})
        output = with_ood(output, run_ood(models, data_dir, out, output, ood, config.suite, registry, suite_progress))
        seconds["out of distribution"] = time.perf_counter() - started
    if config.fleet is not None:
        from towerkit.workflows.fleet import run_fleet, with_fleet

        started = begin(stages.index(FLEET_STAGE))
        fleet_config = config.fleet.model_copy(update={"reuse": config.fleet.reuse or config.reuse})
        single = SHORT_TWO_VIEW if SHORT_TWO_VIEW in models and fleet_config.training == config.one_view_training \
            else REFERENCE

        def fleet_trainer(data: Path, run: Path, training: TrainConfig) -> Any:
            return _run_training(data, None, run, training, registry, train_reporter, config.threads)

        report = run_fleet({REFERENCE: models[REFERENCE]}, single, data_dir, out, output, fleet_config, fleet_trainer,
                           config.suite, registry, suite_progress)
        output = with_fleet(output, report)
        output = replace(output, report=output.report.model_copy(update={"runs": {
            **output.report.runs, "learned on the fleet mix": run_budget(Path(report.fleet_run_dir))}}))
        seconds[FLEET_STAGE] = time.perf_counter() - started
    if config.box_scale is not None:
        from towerkit.workflows.box_scale import run_box_scale, with_box_scale

        started = begin(stages.index(BOX_SCALE_STAGE))
        output = with_box_scale(output, run_box_scale(models, data_dir, output, config.box_scale, config.suite,
                                                      registry, suite_progress))
        seconds[BOX_SCALE_STAGE] = time.perf_counter() - started
    if config.video is not None:
        from towerkit.workflows.video import run_video_stage, with_video

        started = begin(stages.index(VIDEO_STAGE))
        video_config = config.video.model_copy(update={"reuse": config.video.reuse or config.reuse})
        video = run_video_stage(models[REFERENCE], data_dir, out / "video", output.report, video_config, registry,
                                suite_progress, config.threads)
        output = replace(output, report=with_video(output.report, video))
        seconds[VIDEO_STAGE] = time.perf_counter() - started
    write_output(out, output, models)
    if stage is not None:
        stage("done", len(stages), len(stages))
    return BenchmarkOutcome(out, output, seconds)


def seed_role(seed: int) -> str:
    return "master" if seed == MASTER_SEED else "development" if seed == DEVELOPMENT_SEED else "other"


def protocol_note(seed: int) -> str:
    role = seed_role(seed)
    if role == "master":
        return (f"seed {seed}: the benchmark's master seed; no choice (schedules, augmentation, camera dropout, the "
                f"usable-range rule, the track filter) was made on it: they were made on the development seed "
                f"{DEVELOPMENT_SEED}")
    if role == "development":
        return f"seed {seed}: the development seed, on which the defaults were chosen: not a held-out measure"
    return f"seed {seed}: neither the master ({MASTER_SEED}) nor the development seed ({DEVELOPMENT_SEED})"


def protocol_record(config: BenchmarkConfig) -> dict[str, Any]:
    """metrics.json `protocol`: the seed and its role, the split and the cameras."""
    d = config.dataset
    return {"seed": d.seed, "seed_role": seed_role(d.seed), "master_seed": MASTER_SEED,
            "development_seed": DEVELOPMENT_SEED, "note": protocol_note(d.seed), "n_scenarios": d.n_scenarios,
            "test_per_time_of_day": d.test_per_time_of_day, "cameras": list(config.cameras), "quick": config.quick}


def run_budget(run_dir: Path) -> dict[str, Any]:
    """A run's training budget from its config.json: planned epochs and samples per epoch, epochs run per phase,
    frame-sets drawn (epochs run x samples per epoch) and training minutes."""
    from towerkit.train import read_config

    config = read_config(run_dir)
    planned = config.training
    per_epoch = planned.get("samples_per_epoch")
    phases = config.metrics.get("phases", []) if isinstance(config.metrics, dict) else []
    run = {p["name"]: int(p["epochs_run"]) for p in phases}
    added = planned.get("add_camera") or {}
    if added:  # camera add: only the new camera's network trained (its two stages' budgets)
        reports = config.metrics.get("add_camera", {}) if isinstance(config.metrics, dict) else {}
        return {"run_dir": str(run_dir), "lineage": list(config.lineage), "add_camera": {
            camera: _add_camera_budget(a, reports.get(camera, {})) for camera, a in added.items()}}
    return {
        "run_dir": str(run_dir),
        "planned_epochs": {k: planned[k]["epochs"] for k in ("calibration", "estimator", "finetune") if k in planned},
        "samples_per_epoch": per_epoch,
        "epochs_run": run,
        "frame_sets_drawn": None if per_epoch is None or not run else int(sum(run.values()) * per_epoch),
        "stopped": {p["name"]: p["stopped"] for p in phases},
        "training_minutes": round(sum(float(p.get("seconds", 0.0)) for p in phases) / 60.0, 2),
        "lineage": list(config.lineage),
    }


def _add_camera_budget(planned: dict[str, Any], report: dict[str, Any]) -> dict[str, Any]:
    """Frame-sets drawn by each add-camera stage: epochs run x samples per epoch where the run recorded its stages
    (`stages`, since issue 15: stage 2 may be skipped), else the planned epochs ("planned": true)."""
    sizes = (planned.get("calibration_samples_per_epoch") or 0, planned.get("samples_per_epoch") or 0)
    stages = report.get("stages")
    if stages:
        return {"stage1_frame_sets": stages[0]["epochs_run"] * sizes[0],
                "stage2_frame_sets": stages[1]["epochs_run"] * sizes[1],
                "stopped": [stage["stopped"] for stage in stages], "seconds": report.get("seconds"),
                "planned": False}
    return {"stage1_frame_sets": planned["calibration"]["epochs"] * sizes[0],
            "stage2_frame_sets": planned["phase"]["epochs"] * sizes[1], "planned": True}


def _robustness(out: Path, data_dir: Path, reference_run: Path, config: BenchmarkConfig, registry: Registry,
                reporter_factory: Callable[[], Any] | None) -> tuple[Any, dict[str, Path]]:
    """Prepare the retrained robustness conditions under OUT/robustness; the evaluation hook that scores them."""
    from towerkit.workflows import robustness

    assert config.robustness is not None
    _check_reusable(data_dir, config)  # the retrained conditions re-simulate config.dataset: it must be data_dir's

    def trainer(data: Path, run: Path, training: TrainConfig, descriptors: tuple[Any, ...]) -> Any:
        from towerkit.data import load_dataset
        from towerkit.train import train

        dataset = load_dataset(data)  # simulated from believed descriptors: not the registry's, so no resolve_airport
        airport = registry.airport(config.airport)
        if reporter_factory is None:
            return train(dataset, airport, config.runway, run, training, descriptors=descriptors)
        with reporter_factory() as reporter:
            return train(dataset, airport, config.runway, run, training, reporter=reporter, descriptors=descriptors)

    runs = robustness.prepare(out / "robustness", reference_run, config.airport, config.runway, config.cameras,
                              config.dataset, config.robustness, registry, trainer, config.reuse, config.threads)

    def hook(geometry: Any, samples: Any) -> Any:
        return robustness.conditions(runs, geometry, samples, data_dir, config.suite.least_squares)

    return hook, runs.runs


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
                  reporter_factory: Callable[[], Any] | None, threads: int, network: Any = None) -> Any:
    config = config.model_copy(update={"threads": threads})
    if reporter_factory is None:
        return _train(data_dir, cameras, out, config, registry, None, network)
    with reporter_factory() as reporter:
        return _train(data_dir, cameras, out, config, registry, reporter, network)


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
