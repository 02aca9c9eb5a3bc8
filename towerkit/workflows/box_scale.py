"""The box-scale stage (issue 12 item 5) of `towerkit evaluate --box-scale` and `towerkit benchmark paper`, and the
`towerkit camera box-scale` fit that writes a corrected run.

Stage: the reference run and the geometric baseline on the test frames with every box scaled by 0.95 / 0.97 / 1.03
/ 1.05 in width and, separately, in height ('before'); then, per condition, the per-camera correction fitted through
the frozen reference model on a short stretch of scaled data with truth, here the run's first validation approach
(held out from its gradient steps, never a test scenario; a few minutes of frame-sets), and scored on the scaled
test frames ('after'). Nothing is trained, so a `--reuse` re-score runs it without retraining.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from towerkit.descriptors import Registry
from towerkit.errors import DataError
from towerkit.evaluate.box_scale import (
    AXES, CHECK_FACTORS, RATIO_LIMIT, SCALE_FACTORS, BoxScaleReport, ScaleRow, scale_bins, scale_row, scaled_set,
    sensitivity_rows, width_checks,
)
from towerkit.evaluate.box_scale_fit import BoxScaleFit, BoxScaleFitConfig, fit_box_scale
from towerkit.evaluate.result import Check
from towerkit.evaluate.samples import EvalSet, eval_set_of
from towerkit.evaluate.suite import GEOMETRIC, Progress, SuiteOptions, SuiteOutput, geometric_result, learned_result


class BoxScaleConfig(BaseModel):
    """Which factors and axes are scored, whether the correction is fitted, and on how many validation approaches."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    factors: tuple[float, ...] = SCALE_FACTORS
    axes: tuple[str, ...] = AXES
    geometric: bool = True
    correct: bool = True
    calibration_approaches: int = 1
    fit: BoxScaleFitConfig = BoxScaleFitConfig()


def calibration_set(run_dir: Path, dataset: Any, approaches: int) -> tuple[EvalSet, str]:
    """The first `approaches` validation scenarios of the run (config.json dataset.split.val) from `dataset`, and a
    description; DataError when the run names none or one of them is a test scenario of the dataset."""
    from towerkit.train import read_config

    split = read_config(run_dir).dataset.get("split", {})
    wanted = list(split.get("val", []))[:approaches]
    if not wanted:
        raise DataError(f"{run_dir / 'config.json'}: dataset.split.val names no validation scenario to fit the "
                        "box-scale correction on (use `towerkit camera box-scale` with a recording)")
    table = dataset.scenarios
    test = set(table.loc[table["split"] == "test", "scenario_id"].astype(str))
    if set(wanted) & test or not set(wanted) <= set(table["scenario_id"].astype(str)):
        raise DataError(f"{dataset.root / 'scenarios.csv'}: the run's validation scenarios {wanted} are not this "
                        "dataset's training scenarios")
    every = eval_set_of(dataset, None)
    chosen = every.take(np.isin(every.scenario_id, wanted)).with_any_detection()
    minutes = (len(chosen) / 30.0) / 60.0
    return chosen, f"validation approach(es) {', '.join(wanted)} of {dataset.root} ({len(chosen)} frame-sets, " \
                   f"about {minutes:.1f} min at 30 fps), boxes scaled as the test's"


def run_box_scale(models: Mapping[str, Path], data_dir: Path, nominal: SuiteOutput,
                  config: BoxScaleConfig = BoxScaleConfig(), options: SuiteOptions = SuiteOptions(),
                  registry: Registry | None = None, progress: Progress | None = None) -> BoxScaleReport:
    """Score the reference run (first of `models`) and the geometric baseline under every box scale, before and
    after the fitted correction; `nominal` is the suite's output on the same test split (its nominal rows)."""
    from towerkit.data import load_dataset
    from towerkit.workflows.evaluate_runs import geometry_of, load_positioner

    started = time.perf_counter()
    registry = registry or Registry.default()
    reference = next(iter(models))
    dataset = load_dataset(data_dir)
    geometry = geometry_of(dataset, registry)
    positioner = load_positioner(Path(models[reference]), geometry)
    samples = nominal.samples
    ls = options.least_squares
    scorers: dict[str, Any] = {reference: lambda s: learned_result(reference, positioner, geometry, s).metrics}
    if config.geometric:
        scorers[GEOMETRIC] = lambda s: geometric_result(GEOMETRIC, geometry, s, ls).metrics
    base = {name: nominal.nominal[name].metrics if name in nominal.nominal else scorer(samples)
            for name, scorer in scorers.items()}
    steps = len(config.axes) * len(config.factors) * (len(scorers) + int(config.correct))
    done = 0

    def step(name: str) -> None:
        nonlocal done
        if progress is not None:
            progress(name, done, steps)
        done += 1

    rows: list[ScaleRow] = sensitivity_rows(scorers, base, samples, config.factors, config.axes, step)  # type: ignore[arg-type]
    where, calibration = None, None
    if config.correct:
        try:
            calibration, where = calibration_set(Path(models[reference]), dataset, config.calibration_approaches)
        except DataError as exc:  # a run without validation approaches: the 'before' table stands alone
            calibration, where = None, f"not fitted: {exc}"
    if calibration is not None:
        for axis in config.axes:
            for factor in config.factors:
                step(f"box scale: fit {axis} x{factor:g}")
                try:
                    fit: BoxScaleFit = fit_box_scale(positioner, scaled_set(calibration, axis, factor),  # type: ignore[arg-type]
                                                     config.fit, where)
                except DataError as exc:  # too short a stretch: said in the report, the 'before' rows stand
                    where = f"not fitted: {exc}"
                    break
                corrected = positioner.with_box_scale(list(fit.factors.values()))
                metrics = learned_result(reference, corrected, geometry, scaled_set(samples, axis, factor)).metrics  # type: ignore[arg-type]
                rows.append(scale_row(reference, axis, factor, metrics, base[reference], corrected=True,  # type: ignore[arg-type]
                                      correction=fit.factors, calibration_m=(fit.before_m, fit.after_m)))
    if progress is not None:
        progress("done", steps, steps)
    return BoxScaleReport(factors=config.factors, axes=config.axes, nominal={n: scale_bins(m, None) for n, m in base.items()},
                          rows=tuple(rows), calibration=where, width_5pct_within_limit=width_checks(rows),
                          seconds=round(time.perf_counter() - started, 1))


def box_scale_check(report: BoxScaleReport, reference: str) -> Check:
    """The done-when check: at +-5 % width every bin of the reference within the limit, after the correction when one
    was fitted."""
    state = "after" if f"{reference} (after)" in report.width_5pct_within_limit else "before"
    passed = report.width_5pct_within_limit.get(f"{reference} ({state})")
    worst = [max((b.ratio_to_nominal or 0.0) for b in r.bins) for r in report.rows
             if r.method == reference and r.axis == "width" and r.corrected == (state == "after")
             and any(abs(r.factor - f) < 1e-9 for f in CHECK_FACTORS)]
    factors = " / ".join(f"{f:g}" for f in CHECK_FACTORS)
    return Check(name=f"{reference} at {factors} width within {RATIO_LIMIT:g}x nominal in every bin ({state} the "
                      "box-scale correction)",
                 passed=passed, detail=f"worst bin ratio {max(worst):.2f}" if worst else "not scored")


def with_box_scale(output: SuiteOutput, report: BoxScaleReport) -> SuiteOutput:
    """The suite output whose report carries the box-scale section and its check."""
    reference = output.report.reference_method or next(iter(report.nominal))
    check = box_scale_check(report, reference)
    checks = (*(c for c in output.report.checks if c.name != check.name), check)
    updated = output.report.model_copy(update={
        "box_scale": report, "checks": checks, "timings_s": {**output.report.timings_s, "box scale": report.seconds}})
    return replace(output, report=updated)





def fit_run_box_scale(run_dir: Path, out_run_dir: Path, recorded: Path | None = None, data: Path | None = None,
                      scenarios: tuple[str, ...] = (), config: BoxScaleFitConfig = BoxScaleFitConfig(),
                      notify: Any = print) -> tuple[BoxScaleFit, str]:
    """`towerkit camera box-scale`: fit the run's per-camera correction on a recording with truth (or on named
    non-test scenarios of a dataset) through its frozen model and write the corrected run; (fit, source)."""
    from towerkit.train import TorchPositioner
    from towerkit.train.box_scale import write_box_scale_run

    positioner = TorchPositioner.load(run_dir)
    if (recorded is None) == (data is None):
        raise DataError("give exactly one of --recorded RECORDING_DIR and --data DATASET_DIR")
    if recorded is not None:
        samples, where = _recording_set(positioner, recorded, notify)
    else:
        samples, where = _dataset_set(Path(data), scenarios)  # type: ignore[arg-type]
    fit = fit_box_scale(positioner.with_box_scale(None), samples, config, where)
    note = (f"box-scale correction fitted on {where}: mean horizontal error {fit.before_m:.1f} -> {fit.after_m:.1f} m "
            f"over {fit.n_frames} frame-sets; " + ", ".join(f"{c} w x{w:g} h x{h:g}" for c, (w, h) in fit.factors.items()))
    write_box_scale_run(run_dir, fit.factors, out_run_dir, note)
    return fit, where


def _recording_set(positioner: Any, recorded: Path, notify: Any) -> tuple[EvalSet, str]:
    from towerkit.evaluate.recorded import eval_set_of_recording
    from towerkit.recorded import align_with_truth, load_recording

    recording = load_recording(recorded)
    airport = positioner.config.airport_descriptor()
    if (recording.meta.airport, recording.meta.runway) != (airport.icao, positioner.config.airport.runway):
        raise DataError(f"{recorded / 'recording.yaml'}: recording is for {recording.meta.airport} "
                        f"{recording.meta.runway}, the model for {airport.icao} {positioner.config.airport.runway}")
    aligned = align_with_truth(recording, positioner.frame, notify)
    samples = eval_set_of_recording(aligned)
    return samples, f"recording {recorded} ({len(samples)} frame-sets with truth)"


def _dataset_set(data: Path, scenarios: tuple[str, ...]) -> tuple[EvalSet, str]:
    from towerkit.data import load_dataset

    dataset = load_dataset(data)
    table = dataset.scenarios
    if not scenarios:
        raise DataError("--data needs --scenario ID (one or more non-test scenarios of the dataset to fit on)")
    known, test = set(table["scenario_id"].astype(str)), set(table.loc[table["split"] == "test", "scenario_id"].astype(str))
    for sid in scenarios:
        if sid not in known:
            raise DataError(f"{data / 'scenarios.csv'}: no scenario {sid!r}")
        if sid in test:
            raise DataError(f"{data / 'scenarios.csv'}: scenario {sid} is a test scenario; fit on others (the test "
                            "frames score the correction)")
    every = eval_set_of(dataset, None)
    samples = every.take(np.isin(every.scenario_id, list(scenarios))).with_any_detection()
    return samples, f"scenario(s) {', '.join(scenarios)} of {data} ({len(samples)} frame-sets)"

__all__ = ["BoxScaleConfig", "box_scale_check", "calibration_set", "fit_run_box_scale", "run_box_scale", "with_box_scale"]
