"""The out-of-distribution stage (issue 17 item 3): re-fly a dataset's test scenarios under each condition of
towerkit.evaluate.ood into OUT/ood/<condition>/ and score the trained runs and the geometric baselines on them.

Only the test scenarios are flown, with their recorded ids, seeds and times of day (scenarios.csv), so the trajectory
draws and the detector-noise streams are the nominal ones: with no override the boxes are the dataset's own, and a
condition changes only the flown path. A run is refused on a condition's dataset exactly as on the nominal one
(towerkit.evaluate.leakage: the scenarios keep their seeds).
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict

from towerkit.descriptors import Registry, descriptor_sha256
from towerkit.errors import DataError
from towerkit.evaluate.accuracy import MethodResult
from towerkit.evaluate.bootstrap import MethodIntervals, method_intervals
from towerkit.evaluate.ood import (
    DEFAULT_CONDITIONS, RATIO_LIMIT, OodCondition, OodReport, condition_approach, ood_report, scored_condition,
    skipped_condition,
)
from towerkit.evaluate.result import Check
from towerkit.evaluate.samples import EvalSet, load_eval_set
from towerkit.evaluate.suite import (
    GEOMETRIC, GEOMETRIC_PRIOR, Geometry, Progress, SuiteOptions, SuiteOutput, frame_bound, geometric_result,
    learned_result,
)
from towerkit.evaluate.bound import summarise_bound
from towerkit.evaluate.tracking import TRACKED, tracked_result
from towerkit.sim.flight.scenarios import ScenarioSpec
from towerkit.sim.flight.trajectory import ApproachConfig
from towerkit.sim.observation.dataset import DatasetConfig


class OodConfig(BaseModel):
    """Which conditions the stage flies; `reuse` keeps a condition's dataset whose manifest matches."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    conditions: tuple[OodCondition, ...] = DEFAULT_CONDITIONS
    reuse: bool = False
    #: Also score the other learned runs (the benchmark's one-view and short-schedule models), not only the reference:
    #: each costs about as much as the geometric baseline per condition (measured: docs/EVALUATION.md).
    all_runs: bool = False
    #: Further runs scored besides the reference, by name (the benchmark's paper-architecture row).
    runs: tuple[str, ...] = ()
    #: Also score the reference model through the track filter: a per-frame Python loop, about half of a condition's
    #: time at 30 fps, so off by default.
    track: bool = False


def folder_name(condition: str) -> str:
    """OUT/ood/<folder>: the condition's name in lower case, a sign before a digit as p/m, other runs as '-'
    ('lateral +30 m' -> 'lateral-p30-m', 'vertical -10 m' -> 'vertical-m10-m')."""
    text = re.sub(r"-(?=\d)", "m", re.sub(r"\+(?=\d)", "p", condition.lower()))
    return re.sub(r"[^a-z0-9.]+", "-", text).strip("-")


def source_config(dataset: Any) -> DatasetConfig:
    """The DatasetConfig the dataset was simulated with, from its manifest (the grid is not needed: the test
    scenarios come from scenarios.csv)."""
    manifest = dataset.manifest
    path = dataset.root / "manifest.json"
    if "approach" not in manifest or "seed" not in dataset.scenarios.columns:
        raise DataError(f"{path}: no approach block or scenario seeds: the out-of-distribution conditions re-fly a "
                        "simulated dataset's test scenarios (`towerkit simulate`)")
    try:
        approach = ApproachConfig.model_validate(manifest["approach"])
        return DatasetConfig(seed=int(manifest["seed"]), n_scenarios=max(1, int(manifest["n_scenarios"])),
                             times_of_day=tuple(dataset.scenarios["time_of_day"].astype(str).unique()),
                             approach=approach, noise=manifest["noise_model"]["config"],
                             max_seconds=manifest.get("max_seconds"))
    except (ValueError, KeyError, TypeError) as exc:
        raise DataError(f"{path}: cannot rebuild the simulation config ({str(exc).splitlines()[0]})") from None


def held_out_specs(dataset: Any, split: str | None = "test") -> list[ScenarioSpec]:
    """The dataset's scenarios of `split` (None: all) as the simulator's specs (recorded id, split, time of day and
    seed): what re-flies them exactly."""
    table = dataset.scenarios
    if split is not None:
        table = table[table["split"].astype(str) == split]
    table = table.sort_values("scenario_id")
    if table.empty:
        what = f"{split} scenario" if split is not None else "scenario"
        raise DataError(f"{dataset.root / 'scenarios.csv'}: no {what} to fly again")
    return [ScenarioSpec(str(r.scenario_id), k, str(r.time_of_day), str(r.split), int(r.seed))
            for k, r in enumerate(table.itertuples())]


def refly_source(data_dir: Path, registry: Registry) -> tuple[Any, Geometry, DatasetConfig, list[ScenarioSpec]]:
    """What re-flying a dataset's test scenarios starts from: the dataset, its geometry, the config it was
    simulated with and its test scenarios as specs (the OOD and the fleet stages)."""
    from towerkit.data import load_dataset
    from towerkit.workflows.evaluate_runs import geometry_of

    dataset = load_dataset(data_dir)
    return dataset, geometry_of(dataset, registry), source_config(dataset), held_out_specs(dataset)


def _matches(out: Path, config: DatasetConfig, specs: list[ScenarioSpec], geometry: Geometry) -> bool:
    """The dataset at `out` is complete (manifest written last) and was flown with exactly this config (fleet mix
    included), these scenarios (as `config.flights` names them) and these camera descriptors."""
    import pandas as pd

    path = out / "manifest.json"
    if not path.is_file():
        return False
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        scenarios = pd.read_csv(out / "scenarios.csv", dtype={"scenario_id": str})
    except (OSError, ValueError):
        return False
    expected_cameras = sorted((c.id, descriptor_sha256(c)) for c in geometry.cameras)
    return (manifest.get("approach") == config.approach.model_dump(mode="json")
            and manifest.get("noise_model", {}).get("config") == config.noise.model_dump(mode="json")
            and manifest.get("max_seconds") == config.max_seconds
            and manifest.get("fleet") == (None if config.fleet is None else config.fleet.types)
            and sorted((c.get("id"), c.get("sha256")) for c in manifest.get("cameras", [])) == expected_cameras
            and list(zip(scenarios["scenario_id"], scenarios["seed"].astype(int)))
            == [(s.scenario_id, s.seed) for s, _ in config.flights(specs)])


def simulate_condition(geometry: Geometry, config: DatasetConfig, specs: list[ScenarioSpec], out: Path,
                       reuse: bool) -> tuple[Path, bool]:
    """Fly `specs` with `config` into `out` (kept when `reuse` and it matches); (directory, reused)."""
    from towerkit.sim.observation.dataset import generate_dataset

    if reuse and _matches(out, config, specs, geometry):
        return out, True
    generate_dataset(geometry.airport, geometry.frame.runway.designator, list(geometry.cameras), config, out,
                     scenarios=specs)
    return out, False


def _intervals(results: Mapping[str, MethodResult], samples: EvalSet, condition: str) -> list[MethodIntervals]:
    return [method_intervals(name, r.errors.euclidean_m, samples.scenario_id, samples.dtt_nm, condition)
            for name, r in results.items()]


def score_set(positioners: Mapping[str, Any], reference: str, geometry: Geometry, samples: EvalSet,
              options: SuiteOptions, track: bool, label: str) -> dict[str, MethodResult]:
    """Every learned run, the reference through the track filter, the geometric baseline and, when the suite has it,
    the geometric baseline with the profile prior, on one set of frames."""
    out: dict[str, MethodResult] = {}
    for name, positioner in positioners.items():
        out[name] = learned_result(name, positioner, geometry, samples, label)
    if track and options.tracks() and reference in out and samples.t_s is not None:
        out[TRACKED] = tracked_result(geometry.frame, samples, out[reference], options.tracker)[0]
    ls = options.least_squares
    out[GEOMETRIC] = geometric_result(GEOMETRIC, geometry, samples, ls, description=label)
    if options.profile_prior_sigma_m is not None and geometry.profile_up_m is not None:
        out[GEOMETRIC_PRIOR] = geometric_result(GEOMETRIC_PRIOR, geometry, samples, ls, description=label,
                                                prior_sigma_m=options.profile_prior_sigma_m)
    return out


def run_ood(
    models: Mapping[str, Path],
    data_dir: Path,
    out_dir: Path,
    nominal: SuiteOutput,
    config: OodConfig = OodConfig(),
    options: SuiteOptions = SuiteOptions(),
    registry: Registry | None = None,
    progress: Progress | None = None,
) -> OodReport:
    """Fly every condition of `config` into `out_dir`/ood/<condition>/ and score the reference run (the first of
    `models`, name -> RUN_DIR; all of them with `config.all_runs`) and the geometric baselines on it; `nominal` is the suite's output on the nominal test split
    (its per-frame results give the nominal rows). Conditions this towerkit cannot fly are skipped with the reason."""
    from towerkit.workflows.evaluate_runs import load_positioner, refuse_seen_scenarios, tracker_for_run

    started = time.perf_counter()
    registry = registry or Registry.default()
    reference = next(iter(models))
    _, geometry, base, specs = refly_source(data_dir, registry)
    scored_runs = dict(models) if config.all_runs else {
        name: run for name, run in models.items() if name == reference or name in config.runs}
    positioners = {name: load_positioner(Path(run), geometry) for name, run in scored_runs.items()}
    if config.track and options.track and options.tracker.measurement is None:
        options = options.model_copy(update={"tracker": tracker_for_run(Path(models[reference]), options.tracker)[0]})
    wanted = set(positioners) | {GEOMETRIC, GEOMETRIC_PRIOR} | ({TRACKED} if config.track else set())
    rows = {r.method: r for r in _intervals({k: v for k, v in nominal.nominal.items() if k in wanted},
                                            nominal.samples, "")}
    nominal_bound = {b.label: b.expected_euclidean_m for b in nominal.report.bound} if options.bound else None
    results = []
    for done, condition in enumerate(config.conditions):
        if progress is not None:
            progress(f"OOD: {condition.name}", done, len(config.conditions))
        t0 = time.perf_counter()
        approach = condition_approach(base.approach, condition)
        if isinstance(approach, str):
            results.append(skipped_condition(condition, approach))
            continue
        data, _ = simulate_condition(geometry, base.model_copy(update={"approach": approach}), specs,
                                     Path(out_dir) / "ood" / folder_name(condition.name), config.reuse)
        samples, flown = load_eval_set(data, split="test")
        refuse_seen_scenarios(models, flown.scenarios, data)
        samples = samples.with_any_detection()
        scored = score_set(positioners, reference, geometry, samples, options, config.track, condition.name)
        bound = None
        if nominal_bound:
            bound = {b.label: b.expected_euclidean_m for b in summarise_bound(frame_bound(geometry, samples), samples.dtt_nm)}
        results.append(scored_condition(condition, _intervals(scored, samples, condition.name), rows, reference,
                                        GEOMETRIC, str(data), time.perf_counter() - t0, bound=bound,
                                        nominal_bound=nominal_bound))
    if progress is not None:
        progress("done", len(config.conditions), len(config.conditions))
    return ood_report(list(rows.values()), results, reference, GEOMETRIC, time.perf_counter() - started)


def ood_checks(ood: OodReport) -> tuple[Check, ...]:
    """The two report checks (issue 17's "done when") over the scored conditions."""
    scored = [c for c in ood.conditions if c.status == "scored"]

    def detail(key: str) -> str:
        failed = [f"{c.condition} ({', '.join(f'{b.bin_nm:g} NM' for b in c.bins if getattr(b, key) is False)})"
                  for c in scored if getattr(c, key) is False]
        skipped = len(ood.conditions) - len(scored)
        return (f"{len(scored)} conditions scored, {skipped} skipped; "
                + (f"fails: {'; '.join(failed)}" if failed else "no failing bin"))

    return (
        Check(name=f"learned within {ood.ratio_limit:g}x its nominal error under every OOD condition, every bin",
              passed=ood.within_1_5x_nominal, detail=detail("within_1_5x_nominal")),
        Check(name="learned at or below the geometric baseline under every OOD condition, every bin",
              passed=ood.at_or_below_geometric, detail=detail("at_or_below_geometric")),
    )


def with_ood(output: SuiteOutput, ood: OodReport) -> SuiteOutput:
    """The suite output whose report carries the OOD section and its two checks."""
    from dataclasses import replace

    names = {c.name for c in ood_checks(ood)}
    checks = (*(c for c in output.report.checks if c.name not in names), *ood_checks(ood))
    report = output.report.model_copy(update={"ood": ood, "checks": checks,
                                              "timings_s": {**output.report.timings_s, "out of distribution": ood.seconds}})
    return replace(output, report=report)


__all__ = ["RATIO_LIMIT", "OodConfig", "folder_name", "ood_checks", "run_ood", "simulate_condition", "source_config",
           "held_out_specs", "refly_source", "with_ood"]
