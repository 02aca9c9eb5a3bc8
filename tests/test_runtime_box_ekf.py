"""`towerkit run --temporal box-ekf`: the box EKF as the runtime's temporal estimator, through the real CLI on a
bundle of a really trained (tiny) model, on a simulated approach's detector-noise boxes with its truth.

The tiny model's per-frame positions are hundreds of metres off; the box EKF reads range from the boxes through the
camera model and the bundle's B738 shape, so it must land far closer to the truth than its seeds, and it must be
causal (a row never changes when later frame-sets are appended)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from .evaluate_helpers import CAMERAS, registry, train_tiny_run
from .test_evaluate_report import towerkit  # noqa: F401  (the in-process CLI runner)

FPS = 10.0


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """A bundle of a tiny trained run, and a test approach's boxes (5 to 2.5 NM at 10 fps) with its truth."""
    pytest.importorskip("torch")
    from towerkit.data import load_dataset
    from towerkit.export import build_bundle
    from towerkit.sim.flight.trajectory import ApproachConfig
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset

    root = tmp_path_factory.mktemp("box-ekf-run")
    reg = registry()
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS],
                     DatasetConfig(n_scenarios=10, approach=ApproachConfig(start_dtt_nm=5.0, fps=FPS),
                                   max_seconds=60.0), root / "data")
    build_bundle(train_tiny_run(root / "data", root / "run", samples_per_epoch=4096), root / "b.tkb")
    data = load_dataset(root / "data")
    scenario = str(data.scenarios.loc[data.scenarios["split"] == "test", "scenario_id"].iloc[0])
    boxes = data.boxes[(data.boxes["scenario_id"] == scenario) & (data.boxes["detected"] == 1)]
    boxes.assign(t_s=boxes["frame"] / FPS, score=0.9)[
        ["frame", "t_s", "camera_id", "x_px", "y_px", "w_px", "h_px", "score"]].to_csv(root / "boxes.csv", index=False)
    data.truth[data.truth["scenario_id"] == scenario].to_csv(root / "truth.csv", index=False)
    return root


def _run(site: Path, monkeypatch, capsys, out: str, *extra: str) -> pd.DataFrame:
    code, _, err = towerkit(monkeypatch, capsys, "run", "--bundle", str(site / "b.tkb"), "--detections",
                            str(site / "boxes.csv"), "--out", str(site / out), "--no-latency", *extra)
    assert code == 0, err
    return pd.read_csv(site / out)


def _errors(rows: pd.DataFrame, truth: pd.DataFrame, along: str = "along_m", cross: str = "cross_m") -> np.ndarray:
    joined = rows.merge(truth, on="frame", suffixes=("", "_true"))
    errors = np.hypot(joined[along] - joined["along_m_true"], joined[cross] - joined["cross_m_true"]).to_numpy()
    assert np.isfinite(errors).mean() > 0.9, np.isfinite(errors).mean()  # nearly every frame-set located
    return errors[np.isfinite(errors)]


def test_the_bundle_carries_the_trained_types_shape(site):
    from towerkit.bundle import open_bundle
    from towerkit.sim.flight.aircraft import aircraft_type

    shape = open_bundle(site / "b.tkb").manifest.aircraft_shape
    b738 = aircraft_type("B738")
    assert shape is not None and shape.type == "B738"
    np.testing.assert_allclose(np.asarray(shape.points_body_m), b738.box_points_body(), rtol=0, atol=1e-12)
    assert shape.pitch_deg == pytest.approx(b738.angle_of_attack_deg - 3.0)


def test_box_ekf_lands_far_closer_to_the_truth_than_its_seeds_and_is_causal(site, monkeypatch, capsys):
    from towerkit.geo import RunwayFrame

    truth = pd.read_csv(site / "truth.csv")
    ekf = _run(site, monkeypatch, capsys, "ekf.csv", "--temporal", "box-ekf")
    assert set(ekf["track"]) <= {"init", "tracking", "coast", "rejected", "restart", "lost"}
    settled = ekf[ekf["frame"] >= ekf["frame"].min() + 10 * FPS]  # after 10 s of boxes
    assert (settled["track"] == "tracking").mean() > 0.9
    frame = RunwayFrame.of(registry().airport("WSSS"), "02L")
    raw_along, raw_cross, _ = frame.geodetic_to_runway(settled["raw_lat_deg"].to_numpy(), settled["raw_lon_deg"].to_numpy(),
                                                       np.zeros(len(settled)))
    raw = _errors(settled.assign(raw_along=raw_along, raw_cross=raw_cross), truth, "raw_along", "raw_cross")
    tracked = _errors(settled, truth)
    # the boxes through the camera model: tens of metres at 2.5-5 NM at most; its seeds are several times worse
    assert tracked.mean() < 40.0 and tracked.mean() < 0.5 * raw.mean(), (tracked.mean(), raw.mean())
    filtered = _errors(_run(site, monkeypatch, capsys, "track.csv").pipe(lambda r: r[r["frame"].isin(settled["frame"])]),
                       truth)
    assert tracked.mean() < filtered.mean()  # the track filter only smooths the tiny model's biased positions
    located = settled[settled["lat_deg"].notna()]
    for column in ("along_sigma_m", "cross_sigma_m", "gs_kt", "tt_threshold_s"):  # derived, as for the filter
        assert located[column].notna().all() and (located[column] > 0).all(), column
    speed = located.merge(truth, on="frame", suffixes=("", "_true"))
    gap_kt = np.abs(speed["gs_kt"] - speed["gs_mps"] * 1.943844)
    assert np.median(gap_kt) < 5.0, gap_kt.describe()  # its state has the ground speed (the filter's is a derivative)
    head = _run(site, monkeypatch, capsys, "head.csv", "--temporal", "box-ekf", "--max-frames", "120")
    pd.testing.assert_frame_equal(head, ekf.iloc[:len(head)].reset_index(drop=True), check_dtype=False)  # causal


def test_box_ekf_refuses_what_it_cannot_do_in_one_line(site, monkeypatch, capsys, tmp_path):
    from benchmarks.untrained_bundle import make_run
    from towerkit.export import build_bundle

    for extra, needle in ((["--smooth-s", "2"], "--smooth-s"), (["--no-track"], "--no-track"),
                          (["--temporal", "kalman"], "--temporal")):
        out = tmp_path / "x.csv"
        args = ["--temporal", "box-ekf", *extra] if extra[0] != "--temporal" else extra
        code, _, err = towerkit(monkeypatch, capsys, "run", "--bundle", str(site / "b.tkb"), "--detections",
                                str(site / "boxes.csv"), "--out", str(out), *args)
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()
    shapeless = build_bundle(make_run(tmp_path / "run", registry()), tmp_path / "u.tkb").path  # no single type
    code, _, err = towerkit(monkeypatch, capsys, "run", "--bundle", str(shapeless), "--detections",
                            str(site / "boxes.csv"), "--out", str(tmp_path / "y.csv"), "--temporal", "box-ekf")
    assert code == 2 and "aircraft shape" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "y.csv").exists()
