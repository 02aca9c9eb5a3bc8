"""The mixed-fleet stage (issue 17 item 4): train a model on a fleet mix, re-fly the test scenarios once per type,
and score Table II per type with and without the type input (towerkit.evaluate.fleet says what each row is).

Datasets, under OUT/fleet/:
- data/: the benchmark's scenario grid (same seed, splits and per-scenario seeds) flown once by every type of the
  mix (ids "<id>-<type>"; the paths and noise streams are the nominal ones): a balanced training set, where 17
  drawn types would leave some types with one approach or none;
- test-<type>/: the nominal test scenarios flown by that type (towerkit.workflows.ood.simulate_condition).
The fleet model trains on data/ (its train split; never a test scenario) with the given schedule; the leakage
guard runs on every test set as on the nominal one.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict

from towerkit.descriptors import Registry
from towerkit.evaluate.bootstrap import MethodIntervals, method_intervals
from towerkit.evaluate.fleet import FleetReport, fleet_report, fleet_type_result, two_camera_means
from towerkit.evaluate.samples import load_eval_set
from towerkit.evaluate.suite import GEOMETRIC, Progress, SuiteOptions, SuiteOutput, geometric_result, learned_result
from towerkit.sim.flight.fleet import DEFAULT_FLEET, TYPE_CLASSES, FleetMix
from towerkit.train.config import TrainConfig

#: Trains a run: (dataset dir, run dir, schedule) -> anything (the benchmark's trainer, with its progress and threads).
Trainer = Callable[[Path, Path, TrainConfig], Any]


class FleetConfig(BaseModel):
    """The mix and the fleet model's schedule (the benchmark gives its short schedule: equal to the single-type
    model the check compares with)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    mix: FleetMix = DEFAULT_FLEET
    training: TrainConfig
    reuse: bool = False


def method_names(reference: str) -> dict[str, str]:
    return {"with_type": f"{reference} + type input", "without_type": f"{reference}, no type input",
            "fleet": "learned on the fleet mix, no type input", "geometric": f"{GEOMETRIC} (type known)"}


def run_fleet(
    models: Mapping[str, Path],
    single_type: str,
    data_dir: Path,
    out_dir: Path,
    nominal: SuiteOutput,
    config: FleetConfig,
    trainer: Trainer,
    options: SuiteOptions = SuiteOptions(),
    registry: Registry | None = None,
    progress: Progress | None = None,
) -> FleetReport:
    """`models`: name -> RUN_DIR, the first the reference (single-type) model; `single_type`: the name of the
    single-type run trained with `config.training` (its nominal row is the check's reference)."""
    from towerkit.workflows.evaluate_runs import geometry_of, load_positioner, refuse_seen_scenarios
    from towerkit.workflows.ood import held_out_specs, refly_source, simulate_condition

    started = time.perf_counter()
    registry = registry or Registry.default()
    reference = next(iter(models))
    dataset, geometry, base, specs = refly_source(data_dir, registry)
    root = Path(out_dir) / "fleet"
    names = {**method_names(reference), "single_type": single_type}
    if progress is not None:
        progress("fleet: simulate and train", 0, len(config.mix.codes) + 1)
    # the whole grid (recorded ids, splits, seeds) flown by every type; kept when `reuse` and it matches
    fleet_data, data_reused = simulate_condition(
        geometry, base.model_copy(update={"fleet": config.mix, "fleet_every_type": True}),
        held_out_specs(dataset, split=None), root / "data", config.reuse)
    fleet_run = Path(out_dir) / "runs" / "fleet"
    if not (data_reused and (fleet_run / "config.json").is_file()):  # new data: the run is trained again
        trainer(fleet_data, fleet_run, config.training)
    positioner = load_positioner(Path(models[reference]), geometry)
    fleet_positioner = load_positioner(fleet_run, geometry)
    trained = positioner.trained_aircraft or str(dataset.manifest["aircraft_type"])
    nominal_rows = [method_intervals(name, nominal.nominal[name].errors.euclidean_m, nominal.samples.scenario_id,
                                     nominal.samples.dtt_nm) for name in (reference, single_type) if name in nominal.nominal]
    single_row = next((r for r in nominal_rows if r.method == single_type), None)
    single_two = (two_camera_means(nominal.nominal[single_type].errors.euclidean_m, nominal.samples.n_cameras,
                                   nominal.samples.dtt_nm) if single_type in nominal.nominal else {})
    results = []
    for done, code in enumerate(config.mix.codes, start=1):
        if progress is not None:
            progress(f"fleet: {code}", done, len(config.mix.codes) + 1)
        t0 = time.perf_counter()
        approach = base.approach.model_copy(update={"aircraft": code})
        data, _ = simulate_condition(geometry, base.model_copy(update={"approach": approach}), specs,
                                     root / f"test-{code.lower()}", config.reuse)
        samples, flown = load_eval_set(data, split="test")
        refuse_seen_scenarios({**models, "fleet": fleet_run}, flown.scenarios, data)
        samples = samples.with_any_detection()
        typed_geometry = geometry_of(flown, registry)  # sizes the aircraft by its true type (the baseline is told it)
        scale = positioner.size_scale(code)
        scored = {
            names["with_type"]: learned_result(names["with_type"], positioner, typed_geometry, samples, code, scale),
            names["without_type"]: learned_result(names["without_type"], positioner, typed_geometry, samples, code),
            names["fleet"]: learned_result(names["fleet"], fleet_positioner, typed_geometry, samples, code),
            names["geometric"]: geometric_result(names["geometric"], typed_geometry, samples, options.least_squares,
                                                 description=code),
        }
        rows: list[MethodIntervals] = [method_intervals(name, r.errors.euclidean_m, samples.scenario_id, samples.dtt_nm, code)
                                       for name, r in scored.items()]
        fleet_two = two_camera_means(scored[names["fleet"]].errors.euclidean_m, samples.n_cameras, samples.dtt_nm)
        two = {label: (mean, single_two.get(label, (None, None))[0], share) for label, (mean, share) in fleet_two.items()}
        results.append(fleet_type_result(code, TYPE_CLASSES.get(code, ""), typed_geometry.aircraft.span_m, scale,
                                         str(data), rows, names["fleet"], names["with_type"], single_row,
                                         time.perf_counter() - t0, two))
    if progress is not None:
        progress("done", len(config.mix.codes) + 1, len(config.mix.codes) + 1)
    return fleet_report(config.mix.types, trained, str(fleet_data), str(fleet_run), names, nominal_rows, results,
                        time.perf_counter() - started)


def with_fleet(output: SuiteOutput, fleet: FleetReport) -> SuiteOutput:
    """The suite output whose report carries the fleet section and its check."""
    from dataclasses import replace

    from towerkit.evaluate.fleet import fleet_check

    check = fleet_check(fleet)
    checks = (*(c for c in output.report.checks if c.name != check.name), check)
    report = output.report.model_copy(update={"fleet": fleet, "checks": checks,
                                              "timings_s": {**output.report.timings_s, "fleet": fleet.seconds}})
    return replace(output, report=report)


__all__ = ["FleetConfig", "method_names", "run_fleet", "with_fleet"]
