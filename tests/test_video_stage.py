"""The benchmark's video stage (towerkit.workflows.video): a second of one rendered test approach through the runtime's
detection stage, the oracle, the trained model and the track filter, on real components; the stream cache; the
benchmark and CLI wiring.

The dataset flies its approaches from 3 NM at 30 fps for 1 s (the renderer needs every camera frame), the run is a
one-epoch model of the real trainer. Noon (the test scenario at 12:00), both cameras: the aircraft is ~14 px wide.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from .evaluate_helpers import CAMERAS, registry, train_tiny_run
from .test_evaluate_report import towerkit  # noqa: F401  (the in-process CLI runner)

NOON = "12:00"


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> Path:
    """A benchmark-like directory: data/ (10 approaches from 3 NM, 1 s at 30 fps) and runs/learned/."""
    pytest.importorskip("torch")
    from towerkit.sim.flight.trajectory import ApproachConfig
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset

    root = tmp_path_factory.mktemp("video-stage")
    reg = registry()
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS],
                     DatasetConfig(n_scenarios=10, approach=ApproachConfig(start_dtt_nm=3.0), max_seconds=1.0),
                     root / "data")
    train_tiny_run(root / "data", root / "runs" / "learned", samples_per_epoch=4096)
    return root


def _noon(bench: Path) -> str:
    import pandas as pd

    table = pd.read_csv(bench / "data" / "scenarios.csv")
    return str(table.loc[(table["split"] == "test") & (table["time_of_day"] == NOON), "scenario_id"].iloc[0])


@pytest.fixture(scope="module")
def staged(bench):
    """(first report, config, cache dir): the stage on the noon test approach, one worker (in process)."""
    from towerkit.workflows.video import VideoConfig, run_video_stage

    config = VideoConfig(scenarios=(_noon(bench),))
    cache = bench / "video"
    report = run_video_stage(bench / "runs" / "learned", bench / "data", cache, None, config, registry(), workers=1)
    return report, config, cache


def test_the_detector_finds_the_rendered_aircraft_where_the_renderer_put_it(staged):
    report, _, _ = staged
    assert report.status == "scored" and report.cameras == CAMERAS and len(report.streams) == 2
    assert [r.name for r in report.rows] == ["contrast, per frame", "contrast + track filter", "contrast + box EKF",
                                             "oracle, per frame", "oracle + track filter", "oracle + box EKF"]
    assert [r.method for r in report.rows] == ["per frame", "track filter", "box EKF"] * 2
    assert {s.frames for s in report.streams} == {30} and not any(s.cached for s in report.streams)
    assert all(s.passes.get("roi", 0) >= 25 for s in report.streams)  # acquired, then followed in the ROI
    for row in report.rows:  # every frame-set is (2, 4] NM and located by both detectors
        located = [b for b in row.bins if b.frame_sets]
        assert [b.label for b in located] == ["(2,4]"] and located[0].frame_sets == 30
        assert located[0].detection_rate is not None and located[0].detection_rate >= 0.9
    pooled = report.box_error("contrast", "(2,4]")
    assert pooled.visible == 60 and pooled.recall >= 0.95 and pooled.false_chosen == 0
    assert pooled.centre_err_median_px < 1.5  # a corner-for-centre box would be ~7 px off (half of 14 px)
    assert abs(pooled.width_bias_median_px) < 2.0 and abs(pooled.height_bias_median_px) < 2.0
    assert pooled.width_std_px < 4.0
    oracle = report.box_error("oracle", "(2,4]")
    assert oracle.centre_err_median_px < 1.0 and abs(oracle.width_bias_mean_px) < 1.0  # the noise model's 0.5 px
    assert {b.camera for b in report.box_errors if b.detector == "contrast"} == {"all", *CAMERAS}
    assert report.box_error("contrast", "(2,4]", time_of_day=NOON).visible == 60
    assert set(report.seconds) >= {"render", "detect", "oracle", "streams_wall", "estimate", "track", "box_ekf",
                                   "total"}
    assert report.seconds["render"] > 0 and report.seconds["detect"] > 0


def test_positions_from_the_detector_are_as_good_as_from_the_oracle_boxes(staged):
    report, _, _ = staged
    contrast, oracle = report.row("contrast, per frame").bins[1], report.row("oracle, per frame").bins[1]
    # same model, same frames: sub-pixel boxes give the oracle's error within a factor (a 2 px width bias or a
    # corner-for-centre box moves the tiny model's estimate by hundreds of metres)
    assert contrast.euclidean_m.mean < 3.0 * oracle.euclidean_m.mean + 20.0
    tracked = report.row("contrast + track filter").bins[1]
    assert tracked.located == contrast.located and tracked.euclidean_m.mean < contrast.euclidean_m.mean * 1.5
    ekf = report.row("contrast + box EKF").bins[1]  # the boxes through the camera model, seeded by the same model
    assert ekf.located >= contrast.located - 1 and ekf.euclidean_m.mean < contrast.euclidean_m.mean * 1.5


def test_a_reuse_reads_every_stream_back_and_scores_the_same(staged, bench):
    from towerkit.workflows.video import run_video_stage

    first, config, cache = staged
    assert len(list(cache.glob("*.csv"))) == 2 and len(list(cache.glob("*.json"))) == 2
    again = run_video_stage(bench / "runs" / "learned", bench / "data", cache, None,
                            config.model_copy(update={"reuse": True}), registry(), workers=2)
    assert all(s.cached for s in again.streams)
    assert again.rows == first.rows and again.box_errors == first.box_errors
    assert [s.render_s for s in again.streams] == [s.render_s for s in first.streams]  # the cached stage times


def test_the_cache_key_changes_with_what_makes_the_boxes(bench):
    from towerkit.data import load_dataset
    from towerkit.workflows.evaluate_runs import geometry_of
    from towerkit.workflows.video import VideoConfig, stream_jobs
    from towerkit.workflows.video_streams import stream_key

    dataset = load_dataset(bench / "data")
    config = VideoConfig(scenarios=(_noon(bench),))
    job = stream_jobs(dataset, geometry_of(dataset, registry()), config)[0]
    key = stream_key(job, "code")
    assert stream_key(job, "code") == key and stream_key(job, "other code") != key
    other = stream_jobs(dataset, geometry_of(dataset, registry()),
                        config.model_copy(update={"detector": config.detector.with_settings({"k_sigma": 5.0})}))[0]
    assert stream_key(other, "code") != key
    moved = replace(job, trajectory=job.trajectory.slice(1))
    assert stream_key(moved, "code") != key


def test_box_errors_measure_a_width_bias_and_refuse_corner_boxes():
    from towerkit.evaluate.video import box_error_bins

    n = 40
    truth = np.column_stack([np.full(n, 900.0), np.full(n, 500.0), np.full(n, 14.0), np.full(n, 4.0)])
    dtt = np.linspace(2.1, 3.9, n)
    cams, times = np.full(n, "c1", dtype=object), np.full(n, NOON, dtype=object)
    wide = truth + [0.0, 0.0, 2.0, 0.0]
    pooled = box_error_bins("d", cams, times, dtt, truth, np.ones(n, bool), wide)[1]
    assert pooled.label == "(2,4]" and pooled.on_aircraft == n
    assert pooled.width_bias_mean_px == pytest.approx(2.0) and pooled.width_std_px == pytest.approx(0.0)
    corner = truth - [7.0, 2.0, 0.0, 0.0]  # x, y at the top-left corner: outside the 7 px gate of a 14 px box
    assert box_error_bins("d", cams, times, dtt, truth, np.ones(n, bool), corner)[1].on_aircraft == 0


def test_benchmark_wires_the_stage_and_no_video_drops_it(monkeypatch, capsys, tmp_path):
    from towerkit.errors import DataError
    from towerkit.workflows import benchmark
    from towerkit.workflows.video import VideoConfig

    assert benchmark.BenchmarkConfig().video == VideoConfig()
    seen = []

    def fake(out, config, *args, **kwargs):
        seen.append(config)
        raise DataError("stop here")

    monkeypatch.setattr(benchmark, "run_paper_benchmark", fake)
    for flags, wanted in (([], VideoConfig(start_nm=5.0, max_seconds=4.0)), (["--no-video"], None)):
        code, _, stderr = towerkit(monkeypatch, capsys, "benchmark", "paper", "--quick", "--out", str(tmp_path / "b"),
                                   *flags)
        assert code == 2 and "stop here" in stderr
        assert seen[-1].video == wanted


def test_benchmark_video_writes_the_section_beside_the_box_level_report(bench, tmp_path, monkeypatch, capsys):
    from towerkit.evaluate.result import EvaluationReport, read_report

    code, _, stderr = towerkit(monkeypatch, capsys, "benchmark", "video", "--from", str(tmp_path / "nothing"),
                               "--out", str(tmp_path / "o"))
    assert code == 2 and "missing" in stderr and len(stderr.strip().splitlines()) == 1
    (bench / "metrics.json").write_text(EvaluationReport(dataset={}, noise={}, nominal=()).to_json())
    out = tmp_path / "video"
    shutil.copytree(bench / "video", out / "video")  # the stream cache travels with the directory
    code, stdout, stderr = towerkit(monkeypatch, capsys, "benchmark", "video", "--from", str(bench), "--out", str(out),
                                    "--reuse", "--scenario", _noon(bench), "--threads", "1")
    assert code == 0, stderr
    assert "contrast, per frame" in stdout
    report = read_report(out / "metrics.json")
    assert report.video is not None and report.video.status == "scored" and report.timings_s["video"] > 0
    assert all(s.cached for s in report.video.streams)
    assert [c.name for c in report.checks if c.name.startswith("video:")] == [
        "video: contrast per frame within 1.5x the box-level per-frame error in every bin",
        "video: contrast per frame at or below the paper at 2 NM (16.7 m)",
        "video: contrast + track filter at or below the box-level per-frame error in every bin"]
    assert all(c.passed is None for c in report.checks)  # no box-level rows to compare, no 2 NM frames
    text = (out / "report.md").read_text()
    assert "## Video Table II" in text and "video.png" in text
    assert (out / "video.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "metrics.json").read_text())["video"]["rows"][0]["bins"][1]["frame_sets"] == 30


def test_a_bin_over_the_box_level_ratio_gets_a_note_with_its_box_errors(staged):
    from towerkit.evaluate.video import miss_notes

    report, _, _ = staged
    mean = report.row("contrast, per frame").bins[1].euclidean_m.mean
    assert miss_notes(report.rows, (None, mean, None, None, None), report.box_errors, "contrast", 0.5, 0.03) == []
    (note,) = miss_notes(report.rows, (None, mean / 2.0, None, None, None), report.box_errors, "contrast", 0.5, 0.03)
    pooled = report.box_error("contrast", "(2,4]")
    assert note.startswith(f"4 NM: contrast per frame {mean:.1f} m against {mean / 2:.1f} m box level (2.00x")
    assert f"width {pooled.width_bias_median_px:+.2f} px median" in note and "the oracle on the same frames" in note


def test_runs_are_compared_on_their_validation_scenarios_never_on_test(bench, tmp_path):
    """`towerkit detect-errors compare`: the video path on the scenarios the run held out for validation."""
    import pandas as pd

    from towerkit.train import read_config
    from towerkit.workflows.detector_errors import compare_on_validation

    run = bench / "runs" / "learned"
    result = compare_on_validation({"a": run, "b": run}, bench / "data", tmp_path / "cache", registry(), workers=1)
    val = list(read_config(run).dataset["split"]["val"])
    table = pd.read_csv(bench / "data" / "scenarios.csv", dtype={"scenario_id": str})
    assert result["validation_scenarios"] == sorted(val) and not set(val) & set(table.loc[table["split"] == "test", "scenario_id"])
    assert result["a"] == result["b"]  # the same run on the same rendered frames
    located = [m for m in result["a"]["per_frame_m"] if m is not None]
    assert len(located) == 1 and located[0] > 0  # every frame-set is (2, 4] NM
