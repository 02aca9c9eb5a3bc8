"""Evaluate trained run directories on a dataset: load each as a `TorchPositioner`, build the geometry the baselines
and the bound need from the dataset's manifest and the descriptor tree, run the suite and write the report directory
(`towerkit evaluate`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from towerkit.data import MIXED_FLEET
from towerkit.descriptors import Registry, descriptor_sha256
from towerkit.errors import DataError, ModelMismatchError
from towerkit.evaluate.bootstrap import report_intervals
from towerkit.evaluate.leakage import refuse_seen_test_scenarios
from towerkit.evaluate.accuracy import MethodResult
from towerkit.evaluate.output import write_report_dir
from towerkit.evaluate.result import ConditionResult, EvaluationReport, acceptance_checks
from towerkit.evaluate.samples import EvalSet, load_eval_set
from towerkit.evaluate.suite import Geometry, Progress, SuiteOptions, SuiteOutput, run_suite
from towerkit.evaluate.tracking import is_temporal
from towerkit.geo import RunwayFrame
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.detect.noise import NoiseConfig
from towerkit.sim.flight.profile import vertical_profile
from towerkit.sim.flight.trajectory import ApproachConfig
from towerkit.track import DEFAULT_MEASUREMENT, TrackerConfig, measurement_noise_from_metrics

REFERENCE = "learned"

#: Extra robustness conditions: (geometry, test samples) -> (conditions, (condition, method) -> (result, frames)).
ConditionHook = Callable[[Geometry, EvalSet], tuple[list[ConditionResult], dict[tuple[str, str], tuple[MethodResult, EvalSet]]]]


def geometry_of(dataset: Any, registry: Registry) -> Geometry:
    """Airport, runway, cameras (checked against the sha256 the dataset recorded), aircraft type and noise model of
    a loaded `towerkit.data.Dataset`."""
    manifest = dataset.manifest
    airport = registry.airport(str(manifest["airport"]))
    runway = str(manifest["runway"])
    cameras = []
    for record in sorted(manifest["cameras"], key=lambda c: str(c["id"])):
        camera_id = str(record["id"])
        if camera_id not in registry.cameras:
            raise DataError(f"{dataset.root / 'manifest.json'}: camera {camera_id} is not in the descriptor tree {registry.root}")
        camera = registry.cameras[camera_id]
        if record.get("sha256") and record["sha256"] != descriptor_sha256(camera):
            raise DataError(
                f"{dataset.root / 'manifest.json'}: camera {camera_id} was simulated from another descriptor than "
                f"{registry.paths.get('camera:' + camera_id)} (sha256 differs); re-simulate or pass the matching --root"
            )
        cameras.append(camera)
    noise = NoiseConfig.model_validate(manifest["noise_model"]["config"])
    frame = RunwayFrame.of(airport, runway)
    approach = ApproachConfig.model_validate(manifest["approach"]) if "approach" in manifest else ApproachConfig()
    profile = vertical_profile(frame, approach.default_intercept_nm, approach.glide_slope_transition_m)
    return Geometry(airport, frame, tuple(cameras), aircraft_type(scored_type(dataset)), noise, profile.up_m)


def scored_type(dataset: Any) -> str:
    """The one aircraft type of the test scenarios: the baselines and the bound size the aircraft with it, so a
    mixed-fleet test split is refused (score each type's own dataset: `towerkit benchmark paper`'s fleet stage)."""
    if str(dataset.manifest["aircraft_type"]) != MIXED_FLEET:
        return str(dataset.manifest["aircraft_type"])
    types = dataset.aircraft_types("test")
    if len(types) != 1:
        raise DataError(f"{dataset.root / 'scenarios.csv'}: the test scenarios fly {len(types)} aircraft types "
                        f"({', '.join(types) or 'none'}); the evaluation sizes one type: evaluate a dataset per type")
    return next(iter(types))


def dataset_info(dataset: Any, samples: EvalSet) -> dict[str, Any]:
    m = dataset.manifest
    return {
        "path": str(dataset.root), "airport": m["airport"], "runway": m["runway"], "aircraft": m["aircraft_type"],
        "cameras": ", ".join(samples.camera_ids), "seed": m["seed"],
        "test scenarios": len(set(samples.scenario_id.tolist())), "test frames with a detection": len(samples),
    }


def load_positioner(run_dir: Path, geometry: Geometry) -> Any:
    """TorchPositioner of a run directory, verified against the geometry's airport and its cameras' descriptors."""
    from towerkit.train import TorchPositioner, read_config

    config = read_config(run_dir)
    if config.airport.icao != geometry.airport.icao or config.airport.runway != geometry.frame.runway.designator:
        raise ModelMismatchError(
            f"{run_dir}: model is for {config.airport.icao} {config.airport.runway}, the dataset for "
            f"{geometry.airport.icao} {geometry.frame.runway.designator}"
        )
    by_id = {c.id: c for c in geometry.cameras}
    missing = [c for c in config.camera_ids if c not in by_id]
    if missing:
        raise ModelMismatchError(f"{run_dir}: model cameras {missing} are not in the dataset (it has {sorted(by_id)})")
    return TorchPositioner.load(run_dir, cameras=[by_id[c] for c in config.camera_ids], airport=geometry.airport)


def tracker_for_run(run_dir: Path, base: TrackerConfig = TrackerConfig()) -> tuple[TrackerConfig, str]:
    """The track filter for a run: `base` with the sigma table from the run's validation metrics (config.json), or
    the default table when the run has none; plus a report note saying which."""
    from towerkit.train import read_config

    config = read_config(run_dir)
    noise = measurement_noise_from_metrics(config.metrics, with_height=config.with_height)
    if noise is None:
        return base.with_measurement(DEFAULT_MEASUREMENT), (
            f"track filter: {run_dir} has no per-bin validation metrics; the default sigma table is used")
    along = ", ".join(f"{a:.0f}" for a in noise.along_sigma_m)
    return base.with_measurement(noise), (
        f"track filter: measurement sigma from {run_dir}/config.json {noise.source}: along {along} m per bin")


def refuse_seen_scenarios(models: Mapping[str, Path], scenarios: Any, data_dir: Path) -> None:
    """DataError naming the first test scenario of the dataset that one of the runs trained or validated on."""
    from towerkit.train import read_config

    for run in models.values():
        refuse_seen_test_scenarios(run, read_config(Path(run)).dataset, scenarios, data_dir)


def with_conditions(report: EvaluationReport, conditions: Sequence[ConditionResult], learned: set[str]) -> EvaluationReport:
    """The report with more robustness conditions (a condition of the same name replaces the suite's) and its
    acceptance checks recomputed."""
    names = {c.condition for c in conditions}
    robustness = (*(c for c in report.robustness if c.condition not in names), *conditions)
    reference = report.method(report.reference_method) if report.reference_method else None
    baselines = tuple(m for m in report.nominal if m.method not in learned and not is_temporal(m.method))
    checks = acceptance_checks(reference, baselines, robustness, report.paper_checks, tracked=report.tracked_paper_checks)
    return report.model_copy(update={"robustness": robustness, "checks": checks})


def read_history(run_dir: Path) -> Any:
    path = Path(run_dir) / "history.csv"
    if not path.is_file():
        return None
    import pandas as pd

    return pd.read_csv(path)


def evaluate_runs(
    models: Mapping[str, Path],
    data_dir: Path,
    out_dir: Path | None,
    options: SuiteOptions = SuiteOptions(),
    registry: Registry | None = None,
    progress: Progress | None = None,
    title: str = "towerkit evaluation",
    notes: Sequence[str] = (),
    extra_conditions: ConditionHook | None = None,
    report_fields: Mapping[str, Any] = {},
) -> SuiteOutput:
    """Score the run directories `models` (name -> RUN_DIR; the first is the reference) and the baselines on the
    test split of `data_dir`; write the report directory when `out_dir` is given. Refuses (DataError) a test
    scenario any of the runs trained or validated on. `extra_conditions(geometry, test samples)` adds robustness
    conditions computed outside the suite (towerkit.workflows.robustness); `report_fields` sets report fields
    (protocol, runs)."""
    registry = registry or Registry.default()
    if models:  # fail on a bad run directory before reading the dataset (torch loads only when there are models)
        from towerkit.train import read_config

        for run in models.values():
            read_config(Path(run))
    samples, dataset = load_eval_set(data_dir, split="test")
    refuse_seen_scenarios(models, dataset.scenarios, data_dir)
    samples = samples.with_any_detection()
    geometry = geometry_of(dataset, registry)
    positioners = {name: load_positioner(Path(run), geometry) for name, run in models.items()}
    seeds = {str(s): int(v) for s, v in zip(dataset.scenarios["scenario_id"], dataset.scenarios["seed"])}
    reference = next(iter(models), None)
    model_info = {} if reference is None else {"reference run": str(models[reference])}
    tracker_source = None if options.tracker.measurement is None else options.tracker.measurement.source
    if reference is not None and options.track and options.tracker.measurement is None:
        tracker, source = tracker_for_run(Path(models[reference]), options.tracker)
        options = options.model_copy(update={"tracker": tracker})
        notes, tracker_source = (*notes, source), tracker.measurement.source if tracker.measurement else None
    output = run_suite(geometry, samples, positioners, options, reference, seeds, dataset_info(dataset, samples),
                       model_info, progress)
    kept = dict(output.extra.get("conditions", {}))
    report = output.report
    if extra_conditions is not None:
        conditions, extra_kept = extra_conditions(geometry, samples)
        report, kept = with_conditions(report, conditions, set(models)), {**kept, **extra_kept}
    report = report.model_copy(update={
        "title": title, "notes": tuple(notes), "intervals": report_intervals(output.nominal, output.samples, reference, kept),
        "tracker_sigma_source": tracker_source, **dict(report_fields)})
    output = replace(output, report=report)
    if out_dir is not None:
        write_output(out_dir, output, models)
    return output


def write_output(out_dir: Path, output: SuiteOutput, models: Mapping[str, Path]) -> None:
    """The report directory of `output`, with the reference run's training curves."""
    reference = next(iter(models), None)
    history = read_history(Path(models[reference])) if reference is not None else None
    write_report_dir(out_dir, output, history)
