"""`towerkit run --smooth-s`: rows written late with the fixed-lag smoother's position, through the real CLI on a real
bundle (a height model), and the derived quantities of every tracked row (ground speed, time to threshold,
vertical speed, glide-path deviation) with their sigmas."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from benchmarks.untrained_bundle import approach_boxes, make_run

pytest.importorskip("torch")

from towerkit.export import build_bundle  # noqa: E402
from towerkit.cli.main import app  # noqa: E402
from towerkit.errors import DataError  # noqa: E402

runner = CliRunner()
FPS = 30.0
# two arrivals with a gap longer than the filter's coast: two track segments, smoothed apart
ARRIVALS = (range(0, 45), range(150, 195))
LAG_S = 0.5


@pytest.fixture(scope="module")
def site(tmp_path_factory, registry) -> Path:
    root = tmp_path_factory.mktemp("smoothing")
    build_bundle(make_run(root / "run", registry, with_height=True), root / "b.tkb")
    rows = []
    for camera_id in ("wsss-cam1", "wsss-cam2"):
        for arrival in ARRIVALS:
            boxes = approach_boxes(registry, camera_id, len(arrival), start_nm=5.0)
            jitter = np.random.default_rng(len(rows)).normal(0.0, 0.3, boxes.shape)  # detector-like scatter
            rows += [{"frame": f, "t_s": f / FPS, "camera_id": camera_id, "x_px": b[0], "y_px": b[1], "w_px": b[2],
                      "h_px": b[3], "score": 0.9} for f, b in zip(arrival, boxes + jitter)]
    pd.DataFrame(rows).sort_values(["frame", "camera_id"]).to_csv(root / "both.csv", index=False)
    return root


def run(site: Path, out: str, *extra: str) -> pd.DataFrame:
    result = runner.invoke(app, ["run", "--bundle", str(site / "b.tkb"), "--detections", str(site / "both.csv"),
                                 "--out", str(site / out), "--no-latency", *extra], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return pd.read_csv(site / out)


def test_smoothed_rows_keep_the_frames_raw_estimates_and_statuses_and_state_their_lag(site):
    live = run(site, "live.csv")
    smoothed = run(site, "smoothed.csv", "--smooth-s", str(LAG_S))
    assert list(smoothed["frame"]) == list(live["frame"])
    for column in ("raw_lat_deg", "raw_lon_deg", "raw_h_ell_m", "track", "track_id", "cameras"):
        pd.testing.assert_series_equal(smoothed[column], live[column])
    assert (live["smooth_lag_s"] == 0).all()
    first = smoothed[smoothed["frame"] < 45]
    later = first["smooth_lag_s"].to_numpy()
    # inside a track: at least the lag of later frames of the same track; at its end, what the track had left
    full = first["frame"] <= 44 - LAG_S * FPS
    assert (later[full] >= LAG_S - 1e-6).all() and (later[full] <= LAG_S + 1.0 / FPS + 1e-6).all()
    np.testing.assert_allclose(later[~full], (44 - first["frame"][~full]) / FPS, atol=1e-3)
    assert smoothed["smooth_lag_s"].iloc[-1] == 0.0
    # the smoother moved the positions (not the last frame of each track: nothing came after it)
    moved = (smoothed["lat_deg"] - live["lat_deg"]).abs()
    assert moved[full.reindex(moved.index, fill_value=False)].max() > 1e-7
    for last in (44, 194):
        row = smoothed["frame"] == last
        assert np.allclose(smoothed.loc[row, "lat_deg"], live.loc[row, "lat_deg"], rtol=0, atol=1e-8)
    # the smoothed track is steadier than the live one
    assert smoothed["along_sigma_m"].iloc[:30].mean() < live["along_sigma_m"].iloc[:30].mean()


def test_tracked_rows_carry_the_derived_quantities_with_sigmas(site):
    live = run(site, "derived.csv")
    tracking = live[live["track"] == "tracking"]
    for column in ("gs_kt", "gs_sigma_kt", "tt_threshold_s", "tt_threshold_sigma_s", "vs_fpm", "vs_sigma_fpm",
                   "gp_dev_ft", "gp_dev_sigma_ft", "gp_dev_dots", "gp_dev_sigma_dots", "along_sigma_m",
                   "cross_sigma_m"):
        assert tracking[column].notna().all(), column
    assert (tracking[[c for c in tracking.columns if "sigma" in c]] > 0).all().all()
    # time to threshold is distance over closing speed: consistent with the row's own along and ground speed
    closing = tracking["gs_kt"] / 1.943844  # m/s (on final the ground speed is almost all along-track)
    implied = -tracking["along_m"] / closing
    assert np.allclose(tracking["tt_threshold_s"], implied, rtol=0.05)


def test_smoothing_needs_the_track_filter(site):
    result = runner.invoke(app, ["run", "--bundle", str(site / "b.tkb"), "--detections", str(site / "both.csv"),
                                 "--out", str(site / "x.csv"), "--smooth-s", "2", "--no-track"])
    assert isinstance(result.exception, DataError) and "--smooth-s" in str(result.exception)  # main(): one line, exit 2
    assert not (site / "x.csv").exists()
    bad = runner.invoke(app, ["run", "--bundle", str(site / "b.tkb"), "--detections", str(site / "both.csv"),
                              "--out", str(site / "y.csv"), "--smooth-s", "0"])
    assert isinstance(bad.exception, DataError) and str(bad.exception).startswith("--smooth-s: ")
    assert not (site / "y.csv").exists()
