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

import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict

from towerkit.descriptors import Registry
from towerkit.evaluate.bootstrap import MethodIntervals, method_intervals
from towerkit.evaluate.box_ekf import fleet_hull_bank
from towerkit.evaluate.fleet import FleetReport, fleet_report, fleet_type_result, two_camera_means
from towerkit.evaluate.samples import load_eval_set
from towerkit.evaluate.size_bound import fleet_size_prior, fleet_span_height_prior
from towerkit.evaluate.suite import GEOMETRIC, Progress, SuiteOptions, SuiteOutput, geometric_result, learned_result
from towerkit.sim.flight.aircraft import aircraft_type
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
            "fleet": "learned on the fleet mix, no type input", "geometric": f"{GEOMETRIC} (type known)",
            "tracked_with_type": f"box EKF with the type (seeded by {reference} + type input)",
            "tracked_without_type": "box EKF, size estimated, no type input (seeded by the fleet model)"}


def size_prior_counts(fleet_data: Path, fleet_run: Path) -> dict[str, int]:
    """Type -> approaches of the fleet run's training split (towerkit/train/fit.py widens its spreads by these)."""
    from collections import Counter

    from towerkit.data import load_dataset
    from towerkit.train import read_config

    dataset = load_dataset(fleet_data)
    train = (read_config(fleet_run).dataset.get("split") or {}).get("train")
    if not train:  # a run that did not record its split: every scenario of the dataset
        train = [str(s) for s in dataset.scenarios["scenario_id"]]
    return dict(Counter(dataset.aircraft_of(str(s)) for s in train))


def size_prior_of(fleet_data: Path, fleet_run: Path) -> tuple[float, float]:
    """(mean log span, log-span sigma) of the types the fleet run trained on: the size prior of a track told
    nothing about the type (the sigma is fit.py's fleet_size_spread)."""
    from towerkit.evaluate.size_bound import fleet_size_prior

    return fleet_size_prior(size_prior_counts(fleet_data, fleet_run))


def seed_noise_of(run_dir: Path, tracker: Any) -> Any:
    """The box EKF's seed sigma for a run's per-frame estimates: its validation table at full RMS (as the suite)."""
    from towerkit.track.config import WHITE_FRACTION
    from towerkit.workflows.evaluate_runs import tracker_for_run

    table = tracker_for_run(Path(run_dir), tracker)[0].measurement
    return table.scaled(1.0 / WHITE_FRACTION, f"{table.source} / {WHITE_FRACTION:g} (full RMS)")


def tracked_rows(names: Mapping[str, str], typed_geometry: Any, hull: Any, samples: Any, with_type: Any,
                 fleet_estimate: Any, seed_noise: tuple[Any, Any], ekf: Any,
                 size_prior: tuple[float, float] | tuple[float, float, float, float, float],
                 bank: Any = None) -> dict[str, Any]:
    """The two box EKF rows of one type: with the type (its hull, seeded by the reference + type input) and
    without it (the `hull` type's hull with the size state, seeded by the fleet model); `size_prior` = (mean log
    span, sigma): the uniform size state, or (mean log span, sigma, mean log height, sigma, correlation): the
    span-height one; `seed_noise` = (reference's, fleet run's) seed sigma tables. With `bank`
    (towerkit.evaluate.box_ekf.HullBankSpec: the fleet stage's, chosen on the development seed: docs/TRAINING.md)
    the no-type row is a hull bank of span-height filters instead (`hull` and `size_prior` unused for it)."""
    from dataclasses import replace

    from towerkit.evaluate.box_ekf import box_ekf_result, with_size_state, with_span_height_state

    untyped_geometry = replace(typed_geometry, aircraft=hull)
    sized = (with_size_state(ekf, hull.span_m, *size_prior) if len(size_prior) == 2
             else with_span_height_state(ekf, hull.span_m, hull.height_m, size_prior))
    return {
        names["tracked_with_type"]: box_ekf_result(typed_geometry, samples, with_type, seed_noise[0], ekf,
                                                   names["tracked_with_type"])[0],
        names["tracked_without_type"]: box_ekf_result(untyped_geometry, samples, fleet_estimate, seed_noise[1], sized,
                                                      names["tracked_without_type"], bank)[0],
    }


def type_bounds(typed_geometry: Any, samples: Any, prior_sigma: float, tracker: Any) -> dict[str, Any]:
    """towerkit.evaluate.size_bound.type_bound_bins of one type's test frames (its true hull, the fleet prior)."""
    from towerkit.camera.box_projection import Attitude
    from towerkit.evaluate.posterior_bound import motion_psd_from_trajectories
    from towerkit.evaluate.size_bound import size_bound, type_bound_bins

    attitude = Attitude(samples.heading_deg, samples.pitch_deg, samples.bank_deg)
    size = size_bound(typed_geometry.projector(), samples.runway_m, attitude, samples.true_boxes_px, samples.detected,
                      typed_geometry.noise, prior_sigma, typed_geometry.profile_slope(samples.runway_m[:, 0]))
    psd = (motion_psd_from_trajectories(samples.t_s, samples.runway_m, samples.scenario_id)
           if samples.t_s is not None else (0.0, 0.0, 0.0))
    return type_bound_bins(size, samples, psd, tracker.initial_velocity_sigma_mps)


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
    counts = size_prior_counts(fleet_data, fleet_run)
    size_prior = fleet_size_prior(counts)
    shape_prior = fleet_span_height_prior(counts)  # the tracked row's span-height size state
    hull = aircraft_type(trained)
    bank = fleet_hull_bank(counts, hull.code, options.box_ekf, shape_prior) if options.box_ekf is not None else None
    # each run's own validation table seeds its track (seed_noise_of), so no sigma table is needed in `options`
    tracked = options.track and options.box_ekf is not None
    seeds = ((seed_noise_of(Path(models[reference]), options.tracker), seed_noise_of(fleet_run, options.tracker))
             if tracked else None)
    if not tracked:
        names = {k: v for k, v in names.items() if not k.startswith("tracked_")}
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
        if seeds is not None and samples.t_s is not None and typed_geometry.profile_up_m is not None:
            scored.update(tracked_rows(names, typed_geometry, hull, samples, scored[names["with_type"]],
                                       scored[names["fleet"]], seeds, options.box_ekf, shape_prior, bank))
        bounds = type_bounds(typed_geometry, samples, size_prior[1], options.tracker) if options.bound else None
        rows: list[MethodIntervals] = [method_intervals(name, r.errors.euclidean_m, samples.scenario_id, samples.dtt_nm, code)
                                       for name, r in scored.items()]
        fleet_two = two_camera_means(scored[names["fleet"]].errors.euclidean_m, samples.n_cameras, samples.dtt_nm)
        two = {label: (mean, single_two.get(label, (None, None))[0], share) for label, (mean, share) in fleet_two.items()}
        results.append(fleet_type_result(code, TYPE_CLASSES.get(code, ""), typed_geometry.aircraft.span_m, scale,
                                         str(data), rows, names["fleet"], names["with_type"], single_row,
                                         time.perf_counter() - t0, two,
                                         (names["tracked_without_type"], names["tracked_with_type"]) if seeds else None,
                                         bounds))
    if progress is not None:
        progress("done", len(config.mix.codes) + 1, len(config.mix.codes) + 1)
    return fleet_report(config.mix.types, trained, str(fleet_data), str(fleet_run), names, nominal_rows, results,
                        time.perf_counter() - started, (math.exp(size_prior[0]), size_prior[1]),
                        size_state_words(shape_prior, bank))


def size_state_words(prior: tuple[float, float, float, float, float], bank: Any = None) -> str:
    """The fleet report's words for the no-type track's span-height size state and its prior (and its hull bank)."""
    ms, ss, mh, sh, rho = prior
    hulls = "" if bank is None else (f"one filter per hull of the fleet's classes ({', '.join(h.code for h in bank.hulls)}), "
                                     "the best-fitting one's output, each with the ")
    return (f"{hulls}span-height size state, prior span {math.exp(ms):.1f} m (log sigma {ss:.3f}), height "
            f"{math.exp(mh):.1f} m (log sigma {sh:.3f}), correlation {rho:.3f}, from the fleet run's training split")


def with_fleet(output: SuiteOutput, fleet: FleetReport) -> SuiteOutput:
    """The suite output whose report carries the fleet section and its check."""
    from dataclasses import replace

    from towerkit.evaluate.fleet import fleet_check, fleet_tracked_check

    new = [c for c in (fleet_check(fleet), fleet_tracked_check(fleet)) if c is not None]
    names = {c.name for c in new}
    checks = (*(c for c in output.report.checks if c.name not in names), *new)
    report = output.report.model_copy(update={"fleet": fleet, "checks": checks,
                                              "timings_s": {**output.report.timings_s, "fleet": fleet.seconds}})
    return replace(output, report=report)


__all__ = ["FleetConfig", "method_names", "run_fleet", "with_fleet"]
