"""The benchmark protocol (issue 11): no scoring on seen scenarios, no test-split sigma table, approach-bootstrap
intervals, and robustness rows whose learned model really met the wrong descriptors."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from towerkit.track.config import WHITE_FRACTION
from towerkit.errors import DataError
from towerkit.evaluate.bootstrap import method_intervals
from towerkit.evaluate.leakage import seen_scenarios
from towerkit.evaluate.suite import GEOMETRIC, SuiteOptions
from towerkit.workflows.evaluate_runs import REFERENCE, evaluate_runs, tracker_for_run
from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset
from towerkit.sim.flight.scenarios import scenario_grid
from towerkit.sim.flight.trajectory import ApproachConfig
from towerkit.track import DEFAULT_MEASUREMENT, measurement_noise_from_metrics

from .evaluate_helpers import CAMERAS, registry
from .test_evaluate_report import dataset, run_dir  # noqa: F401  (module fixtures: 10 scenarios, a tiny run)

NO_EXTRAS = SuiteOptions(baselines=False, bound=False, camera_missing=False, miscalibration_deg=(), noise_factor=None,
                         track=False)


@pytest.fixture(scope="module")
def overlapping(tmp_path_factory) -> Path:
    """15 scenarios of the same master seed: its test scenario s07 is a train/validation scenario of the 10-scenario
    run (a scenario's seed depends on the master seed and its index only)."""
    out = tmp_path_factory.mktemp("protocol") / "data15"
    reg = registry()
    config = DatasetConfig(n_scenarios=15, approach=ApproachConfig(fps=0.5), max_seconds=20.0)
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS], config, out)
    return out


def _towerkit(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    from towerkit.cli.main import main

    monkeypatch.setattr(sys, "argv", ["towerkit", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    return int(exit_info.value.code or 0), capsys.readouterr().err


def test_evaluate_refuses_a_dataset_that_shares_a_training_scenario(run_dir, overlapping, tmp_path, monkeypatch, capsys):
    seen = {s.scenario_id for s in seen_scenarios(json.loads((run_dir / "config.json").read_text())["dataset"])}
    shared = sorted(s.scenario_id for s in scenario_grid(15, 0) if s.split == "test" and s.scenario_id in seen)
    assert shared == ["s07"]
    code, stderr = _towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--data", str(overlapping),
                             "--out", str(tmp_path / "r"))
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in stderr
    assert "test scenario s07" in lines[0] and "scenarios.csv" in lines[0] and str(run_dir) in lines[0]
    assert not (tmp_path / "r").exists()


def test_benchmark_with_model_and_data_refuses_before_training(run_dir, overlapping, tmp_path):
    from towerkit.workflows.benchmark import BenchmarkConfig, run_paper_benchmark

    config = BenchmarkConfig.quick_config(data_dir=overlapping, model_dir=run_dir)
    with pytest.raises(DataError, match="test scenario s07 has the seed of (training|validation) scenario s07"):
        run_paper_benchmark(tmp_path / "bench", config, registry())
    assert not (tmp_path / "bench" / "runs").exists()  # the one-view model was never trained


def test_seen_scenarios_of_an_older_run_come_from_its_master_seed(run_dir):
    block = json.loads((run_dir / "config.json").read_text())["dataset"]
    recorded = {s.scenario_id: s for s in seen_scenarios(block)}
    legacy = {s.scenario_id: s for s in seen_scenarios({k: v for k, v in block.items() if k != "fit_scenarios"})}
    assert set(recorded) == set(legacy) == set(block["split"]["train"]) | set(block["split"]["val"])
    assert all(recorded[k].seed == legacy[k].seed for k in recorded)
    assert all(recorded[k].start is not None and legacy[k].start is None for k in recorded)
    grid = {s.scenario_id: s.seed for s in scenario_grid(10, 0)}
    assert all(legacy[k].seed == grid[k] for k in legacy)


def test_the_sigma_table_never_comes_from_the_test_split(run_dir, dataset, tmp_path):
    config = json.loads((run_dir / "config.json").read_text())
    assert "bins" in config["metrics"]["test"] and "val" in config["metrics"]
    assert measurement_noise_from_metrics({"test": config["metrics"]["test"]}) is None
    # the one-view columns are the validation split's too, and never a table on their own
    assert measurement_noise_from_metrics({"test": config["metrics"]["test"],
                                           "val_one_view": config["metrics"]["val_one_view"]}) is None
    output = evaluate_runs({REFERENCE: run_dir}, dataset, None, NO_EXTRAS.model_copy(update={"track": True}), registry())
    assert output.report.tracker_sigma_source == (f"metrics.val (rms x{WHITE_FRACTION:g}); "
                                                  "one view: metrics.val_one_view")
    no_val = tmp_path / "run-without-validation"  # as `train --val-scenarios 0` writes it: test metrics only
    shutil.copytree(run_dir, no_val)
    config["metrics"].pop("val")
    (no_val / "config.json").write_text(json.dumps(config))
    tracker, note = tracker_for_run(no_val)
    assert tracker.measurement == DEFAULT_MEASUREMENT and "default sigma table" in note
    assert "test" not in tracker.measurement.source


def test_bootstrap_resamples_approaches_not_frames():
    rng = np.random.default_rng(0)
    approach = np.repeat([f"s{k}" for k in range(5)], 200)
    level = np.repeat([10.0, 20.0, 30.0, 40.0, 50.0], 200)
    values = level + rng.normal(0.0, 1.0, approach.size)
    dtt = np.full(approach.size, 5.0)  # every frame in the (4,6] bin
    one = method_intervals("m", values, approach, dtt)
    bin6 = one.bin(6.0)
    assert bin6.n_approaches == 5 and bin6.n_frames == 1000 and bin6.mean == pytest.approx(values.mean())
    assert bin6.low < 20.0 and bin6.high > 40.0  # the spread between approaches, not the frame noise
    many = method_intervals("m", np.repeat(values, 4), np.repeat(approach, 4), np.repeat(dtt, 4))
    assert many.bin(6.0).high - many.bin(6.0).low == pytest.approx(bin6.high - bin6.low, rel=0.05)
    assert one.bin(2.0).mean is None and one.overall.mean == pytest.approx(bin6.mean)
    better = method_intervals("better", values - 3.0 - rng.uniform(0, 1, values.size), approach, dtt,
                              reference=("m", values))
    diff = better.difference_by_distance[2]
    assert diff.high < 0.0 and diff.low > -4.5  # better on every approach: the paired interval excludes 0
    assert better.bin(6.0).low < bin6.high  # while the two means' own intervals overlap


def test_retrained_miscalibration_rows_differ_from_nominal_and_the_bump_is_recovered(dataset, run_dir, tmp_path):
    from towerkit.workflows import robustness
    from towerkit.workflows.benchmark import BenchmarkConfig, run_paper_benchmark
    from towerkit.train import AddCameraConfig, PhaseConfig, TrainConfig

    tiny = TrainConfig(val_scenarios=1, batch_size=256, samples_per_epoch=2000, calibration=PhaseConfig(epochs=1, lr=2e-3),
                       estimator=PhaseConfig(epochs=1, lr=1e-3), finetune=PhaseConfig(epochs=0, lr=1e-4))
    add = AddCameraConfig(batch_size=256, samples_per_epoch=2000, calibration_samples_per_epoch=2000,
                          calibration=PhaseConfig(epochs=1, lr=2e-3), phase=PhaseConfig(epochs=1, lr=2e-3),
                          usable_range=False)
    config = BenchmarkConfig.quick_config(
        data_dir=dataset, model_dir=run_dir, one_view_cameras=(), same_budget_two_view=True, one_view_training=tiny,
        dataset=DatasetConfig(n_scenarios=10, seed=0, approach=ApproachConfig(fps=0.5)),
        robustness=robustness.RobustnessConfig(miscalibration_deg=(0.5,), miscalibration_patterns=("common",),
                                               training=tiny, add_camera=add),
        suite=SuiteOptions(baselines=False, bound=False, camera_missing=False, miscalibration_deg=(0.5,),
                           miscalibration_patterns=("common",), noise_factor=None, track=False),
    )
    stages: list[str] = []
    out = tmp_path / "bench"
    report = run_paper_benchmark(out, config, registry(), stage=lambda name, *_: stages.append(name)).output.report
    assert stages == ["simulate", "train learned", "train two-view (short schedule)", "robustness: simulate and train",
                      "evaluate", "out of distribution", "box scale", "video: render, detect, score", "done"]
    conditions = {c.condition: c for c in report.robustness}
    miscal = conditions["miscalibration 0.5 deg common"]  # replaces the suite's geometric-only row of that name
    assert [m.method for m in miscal.methods] == [robustness.SHORT_TWO_VIEW, GEOMETRIC]
    learned, nominal = miscal.methods[0], report.method(robustness.SHORT_TWO_VIEW)  # same schedule, true descriptors
    assert learned.n_frames == nominal.n_frames
    assert learned.overall.euclidean_m.mean != pytest.approx(nominal.overall.euclidean_m.mean, rel=1e-6)
    assert [b.euclidean_m.mean for b in learned.by_distance] != [b.euclidean_m.mean for b in nominal.by_distance]
    trained_on = json.loads((out / "robustness" / "data" / "miscal-0.5-common" / "manifest.json").read_text())
    assert {c["id"]: c["sha256"] for c in trained_on["cameras"]} != \
        {c["id"]: c["sha256"] for c in json.loads((dataset / "manifest.json").read_text())["cameras"]}
    check = next(c for c in report.checks if "descriptor errors" in c.name)
    assert check.passed is not None and "miscalibration 0.5 deg common" in check.detail
    bumped = [c for c in report.robustness if c.kind == "pose_drift"]
    assert [c.condition for c in bumped] == ["wsss-cam2 bumped az +0.5, el +0.5 deg, no retraining",
                                             "wsss-cam2 bumped az +0.5, el +0.5 deg, after camera add"]
    assert [m.method for m in bumped[1].methods] == [robustness.READDED, robustness.RESURVEYED]
    readded = json.loads((out / "robustness" / "runs" / "learned-wsss-cam2-readded" / "config.json").read_text())
    reference = json.loads((run_dir / "config.json").read_text())
    assert {c["id"]: c["sha256"] for c in readded["cameras"]}["wsss-cam2"] != \
        {c["id"]: c["sha256"] for c in reference["cameras"]}["wsss-cam2"]
    assert report.interval(robustness.SHORT_TWO_VIEW, "miscalibration 0.5 deg common") is not None
    assert report.interval(robustness.SHORT_TWO_VIEW).versus == REFERENCE
    assert report.protocol["seed"] == 0 and report.protocol["seed_role"] == "development"
    budget = report.runs[robustness.SHORT_TWO_VIEW]
    assert budget["frame_sets_drawn"] == 2 * 2000 and budget["epochs_run"] == {"calibration": 1, "estimator": 1, "finetune": 0}
    assert "Training budget of 'learned two-view (short schedule)': 4,000 frame-sets" in (out / "report.md").read_text()
