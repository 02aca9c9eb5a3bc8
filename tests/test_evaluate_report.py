"""End to end on a tiny simulated dataset: the suite, the report directory, and `towerkit evaluate` on a trained run."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd
import pytest

from towerkit.evaluate.result import read_report
from towerkit.evaluate.suite import GEOMETRIC, GEOMETRIC_PRIOR, SuiteOptions
from towerkit.evaluate.box_ekf import BOX_EKF
from towerkit.evaluate.tracking import TRACKED, smoothed_name
from towerkit.workflows.evaluate_runs import evaluate_runs
from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset
from towerkit.sim.flight.trajectory import ApproachConfig

from .evaluate_helpers import CAMERAS, registry, train_tiny_run

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SMALL_SUITE = SuiteOptions(miscalibration_deg=(0.5,), miscalibration_patterns=("common",))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """10 full approaches (5 train, 5 test, one test per time of day) at one frame every 2 s."""
    out = tmp_path_factory.mktemp("evaluate") / "data"
    reg = registry()
    config = DatasetConfig(n_scenarios=10, approach=ApproachConfig(fps=0.5))
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS], config, out)
    return out


@pytest.fixture(scope="module")
def run_dir(dataset, tmp_path_factory) -> Path:
    return train_tiny_run(dataset, tmp_path_factory.mktemp("evaluate") / "run")


def test_suite_without_a_model_writes_a_complete_report(dataset, tmp_path):
    out = tmp_path / "report"
    output = evaluate_runs({}, dataset, out, SMALL_SUITE, registry())
    report = output.report
    names = [m.method for m in report.nominal]
    assert names == [GEOMETRIC, "monocular wsss-cam1", "monocular wsss-cam2", GEOMETRIC_PRIOR]
    assert [c.condition for c in report.robustness] == [
        "without wsss-cam1", "without wsss-cam2", "miscalibration 0.5 deg common", "noise x2"]
    assert len(report.bound) == 5 and set(report.bound_by_camera_count) <= {"1 camera", "2 cameras"}
    assert report.dataset["test scenarios"] == 5
    for name in ("report.md", "metrics.json", "predictions.csv", "trajectories.png", "error_vs_distance.png",
                 "latlon_error.png", "methods.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "methods.png").read_bytes()[:8] == PNG_MAGIC
    assert read_report(out / "metrics.json") == report
    text = (out / "report.md").read_text()
    assert "16.7 ± 28.2" in text and "Cramér-Rao bound" in text and "## Robustness" in text
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporaries


def towerkit(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    """Run the console entry point in-process (torch is already loaded): exit code, stdout, stderr."""
    from towerkit.cli.main import main

    monkeypatch.setattr(sys, "argv", ["towerkit", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    out, err = capsys.readouterr()
    return int(exit_info.value.code or 0), out, err


def test_evaluate_cli_scores_a_trained_run(dataset, run_dir, tmp_path, monkeypatch, capsys):
    out = tmp_path / "report"
    code, stdout, stderr = towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--data", str(dataset),
                                    "--out", str(out), "--no-robustness", "--no-baselines", "--no-bound",
                                    "--extra", f"again={run_dir}")
    assert code == 0, stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["reference_method"] == "learned"
    assert [m["method"] for m in metrics["nominal"]] == ["learned", "again", TRACKED, smoothed_name(3.0), BOX_EKF]
    assert metrics["nominal"][0]["by_distance"] == metrics["nominal"][1]["by_distance"]  # same run, same numbers
    learned, tracked = metrics["nominal"][0], metrics["nominal"][2]
    assert learned["n_predicted"] == learned["n_frames"] > 0  # the two-camera model predicts every frame with a box
    assert tracked["n_frames"] == learned["n_frames"] and tracked["n_predicted"] > 0
    assert metrics["tracked_method"] == TRACKED and len(metrics["tracked_paper_checks"]) == 5
    checks = [c["name"] for c in metrics["checks"]]
    assert checks.index("learned + track filter at or below the paper's Table II in every bin") == \
        checks.index("learned at or below the paper's Table II (Euclidean mean) in every bin") + 1
    assert metrics["robustness"] == [] and len(metrics["paper_checks"]) == 5
    text = (out / "report.md").read_text()
    assert "## Table II: learned" in text and "training_curves.png" in text
    assert f"## Table II: {TRACKED}, test scenarios (tracked" in text and "metrics.val" in text
    predictions = pd.read_csv(out / "predictions.csv")
    assert set(predictions["track_status"]) <= {"init", "tracking", "coast", "rejected", "lost"}
    assert (predictions["track_status"] == "init").sum() >= 5  # one track per test approach
    assert (out / "training_curves.png").read_bytes()[:8] == PNG_MAGIC
    assert "learned" in stdout and "wrote" in stdout


def test_evaluate_cli_reports_a_bad_run_directory_in_one_line(dataset, tmp_path, monkeypatch, capsys):
    code, _, stderr = towerkit(monkeypatch, capsys, "evaluate", "--model", str(tmp_path), "--data", str(dataset),
                               "--out", str(tmp_path / "r"))
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "config.json" in lines[0] and "Traceback" not in stderr
    assert not (tmp_path / "r").exists()


def test_evaluate_cli_rejects_a_dataset_directory_that_is_not_one(run_dir, tmp_path, monkeypatch, capsys):
    code, _, stderr = towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--data", str(tmp_path),
                               "--out", str(tmp_path / "r"))
    assert code == 2 and "manifest.json" in stderr and len(stderr.strip().splitlines()) == 1


def test_evaluate_cli_checks_extra_runs(dataset, run_dir, tmp_path, monkeypatch, capsys):
    code, _, stderr = towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--data", str(dataset),
                               "--out", str(tmp_path / "r"), "--extra", "no-equals-sign")
    assert code == 2 and "NAME=RUN_DIR" in stderr


def test_benchmark_reuses_a_dataset_and_a_run_and_reports_its_stages(dataset, run_dir, tmp_path):
    from towerkit.workflows.benchmark import BenchmarkConfig, run_paper_benchmark

    stages: list[tuple[str, int, int]] = []
    config = BenchmarkConfig.quick_config(
        data_dir=dataset, model_dir=run_dir, one_view_cameras=(),
        suite=SuiteOptions(baselines=False, bound=False, camera_missing=False, miscalibration_deg=(), noise_factor=None),
    )
    outcome = run_paper_benchmark(tmp_path / "bench", config, registry(), stage=lambda *a: stages.append(a))
    assert [s[0] for s in stages] == ["simulate", "train learned", "evaluate", "out of distribution", "box scale",
                                      "video: render, detect, score", "done"]
    video = outcome.output.report.video  # a dataset at 0.5 fps: nothing to render at the cameras' 30 fps
    assert video is not None and video.status == "skipped" and "0.5 fps" in video.reason
    assert "Not run:" in (tmp_path / "bench" / "report.md").read_text()
    assert not (tmp_path / "bench" / "data").exists() and not (tmp_path / "bench" / "runs").exists()
    report = outcome.output.report
    assert "--quick" in report.title and report.reference_method == "learned"
    assert (tmp_path / "bench" / "report.md").read_text().startswith("# towerkit paper benchmark (--quick")
    assert BenchmarkConfig().cameras == ("wsss-cam1", "wsss-cam2") and BenchmarkConfig().dataset.n_scenarios == 25


def test_benchmark_reuse_refuses_a_dataset_of_another_protocol(dataset):
    from towerkit.errors import DataError
    from towerkit.workflows.benchmark import BenchmarkConfig, _check_reusable

    _check_reusable(dataset, BenchmarkConfig.quick_config())  # 10 scenarios, seed 0, the two paper cameras
    with pytest.raises(DataError, match="10 scenarios.*needs 25"):
        _check_reusable(dataset, BenchmarkConfig())


def test_one_bin_label_everywhere():
    """docs/CONVENTIONS.md section 3: the bin (0,2] is printed '2 NM' by every table, report, plot and command."""
    from towerkit.evaluate.stats import bin_labels, bin_title

    assert [bin_title(label) for label in bin_labels()] == ["2 NM", "4 NM", "6 NM", "8 NM", "10 NM"]
    assert bin_title(10.0) == bin_title("(8,10]") == "10 NM"


def test_trained_run_is_scored_in_runway_metres_with_one_wgs84_conversion_per_method(dataset, run_dir, monkeypatch):
    """The learned method and its track-filter twin are each converted to WGS84 once (for the latitude/longitude
    columns, the geodesic error, MAPE); their errors equal the path this replaced (the positioner's WGS84, then
    along/cross from latitude/longitude), computed here independently from the run's TorchPositioner."""
    import numpy as np

    from towerkit.evaluate.stats import Summary
    from towerkit.geo import RunwayFrame, geodesic_inverse
    from towerkit.train import TorchPositioner

    calls = []
    convert = RunwayFrame.runway_to_geodetic
    monkeypatch.setattr(RunwayFrame, "runway_to_geodetic", lambda self, *a: calls.append(1) or convert(self, *a))
    options = SuiteOptions(baselines=False, bound=False, camera_missing=False, miscalibration_deg=(), noise_factor=None,
                           box_ekf=None)  # the box EKF projects through WGS84 at every step: it is its model, not scoring
    output = evaluate_runs({"learned": run_dir}, dataset, None, options, registry())
    assert list(output.nominal) == ["learned", TRACKED, smoothed_name(3.0)] and len(calls) == 3
    monkeypatch.undo()

    samples, positioner = output.samples, TorchPositioner.load(run_dir)
    assert positioner.camera_ids == samples.camera_ids
    positions = positioner.predict_batch(np.nan_to_num(samples.boxes_px, nan=0.0), samples.detected)
    frame = positioner.frame
    lat, lon, _ = frame.runway_to_geodetic(positions.along_m, positions.cross_m, np.zeros(len(samples)))
    along, cross, _ = frame.geodetic_to_runway(lat, lon, samples.h_ell_m)
    t_along, t_cross, _ = frame.geodetic_to_runway(samples.lat_deg, samples.lon_deg, samples.h_ell_m)
    _, distance = geodesic_inverse(samples.lat_deg, samples.lon_deg, lat, lon)
    learned = output.nominal["learned"]
    np.testing.assert_array_equal(learned.pred_runway_m, positions.runway_m)
    np.testing.assert_array_equal(learned.pred_lat_deg, lat)
    np.testing.assert_allclose(learned.errors.along_m, along - t_along, rtol=0, atol=1e-8)
    np.testing.assert_allclose(learned.errors.cross_m, cross - t_cross, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(learned.errors.euclidean_m, distance)
    overall = learned.metrics.overall
    assert overall.lat_1e5deg == Summary.of((lat - samples.lat_deg) * 1e5)
    assert overall.euclidean_m == Summary.of(distance)
    assert overall.along_abs_m.mean == pytest.approx(np.abs(along - t_along).mean(), abs=1e-8)
