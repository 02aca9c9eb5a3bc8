"""The causal track filter (towerkit.track) on synthetic straight approaches: smoothing, gating, coasting, restart."""

from __future__ import annotations

import math

import numpy as np
import pytest

from towerkit.track import (
    DEFAULT_MEASUREMENT,
    MeasurementNoise,
    Tracker,
    TrackerConfig,
    measurement_noise_from_metrics,
    track_positions,
)
from towerkit.track.config import WHITE_FRACTION
from towerkit.track.kalman import chi2_quantile, motion_model

FPS = 30.0
TOUCHDOWN_M = 286.0
#: A flat 20 m along / 2 m cross sigma at every distance: the white noise the synthetic measurements get.
FLAT = MeasurementNoise(bins_nm=(10.0,), along_sigma_m=(20.0,), cross_sigma_m=(2.0,), up_sigma_m=(3.0,))
CONFIG = TrackerConfig(measurement=FLAT, process_psd=(1.0, 0.1, 0.1))


def straight_approach(seconds: float = 60.0, speed_mps: float = 80.0) -> tuple[np.ndarray, np.ndarray]:
    """Times and true (along, cross) of an aircraft flying down the centreline from ~6 NM."""
    t = np.arange(0.0, seconds, 1.0 / FPS)
    along = -11_000.0 + speed_mps * t
    return t, np.stack([along, np.full_like(t, 3.0)], axis=1)


def noisy(truth: np.ndarray, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return truth + rng.normal(size=truth.shape) * np.array([20.0, 2.0])


def rms(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def test_filter_removes_most_of_white_noise_on_a_straight_approach():
    t, truth = straight_approach()
    z = noisy(truth)
    tracked = track_positions(t, z, CONFIG, TOUCHDOWN_M)
    settled = t > 5.0  # after the start-up transient
    raw, filtered = rms(z[settled] - truth[settled]), rms(tracked.position_m[settled] - truth[settled])
    assert raw == pytest.approx(20.1, rel=0.05)
    assert filtered < raw / 4  # steady-state sigma of this filter is ~3.5 m along
    assert tracked.status[0] == "init" and set(tracked.status[1:]) <= {"tracking", "rejected"}


def test_input_arrays_are_not_modified():
    t, truth = straight_approach(10.0)
    z = noisy(truth)
    before = z.copy()
    track_positions(t, z, CONFIG, TOUCHDOWN_M)
    np.testing.assert_array_equal(z, before)


def test_an_outlier_measurement_is_rejected_by_the_gate():
    t, truth = straight_approach(20.0)
    z = noisy(truth, seed=1)
    k = int(15.0 * FPS)
    z[k, 0] += 400.0  # 20 sigma
    tracked = track_positions(t, z, CONFIG, TOUCHDOWN_M)
    assert tracked.status[k] == "rejected"
    assert abs(tracked.position_m[k, 0] - truth[k, 0]) < 15.0  # the prediction, not the outlier
    # besides the outlier only the gate's false alarms: 0.1 % of ~600 frames (measured 0.12 % over 30 seeds)
    assert tracked.counts()["rejected"] <= 5


def test_a_gap_coasts_then_the_track_restarts():
    t, truth = straight_approach(30.0)
    z = noisy(truth, seed=2)
    short = (t >= 10.0) & (t < 11.0)  # 1 s without measurements: coast on the velocity
    long = (t >= 20.0) & (t < 25.0)  # 5 s: longer than max_coast_s = 2 s
    z[short | long] = np.nan
    tracked = track_positions(t, z, CONFIG, TOUCHDOWN_M)
    assert set(tracked.status[short]) == {"coast"}
    assert np.abs(tracked.position_m[short, 0] - truth[short, 0]).max() < 15.0
    within = long & (t <= 22.0 - 1e-9)
    assert set(tracked.status[within]) == {"coast"}
    assert set(tracked.status[long & (t > 22.0 + 1e-9)]) == {"lost"}
    assert np.isnan(tracked.position_m[long & (t > 22.0 + 1e-9)]).all()
    first_after = np.flatnonzero(t >= 25.0)[0]
    assert tracked.status[first_after] == "init"
    np.testing.assert_array_equal(tracked.position_m[first_after], z[first_after])
    assert tracked.status[first_after + 1] == "tracking"


def test_filter_is_deterministic_and_streaming_equals_batch():
    t, truth = straight_approach(15.0)
    z = noisy(truth, seed=3)
    a = track_positions(t, z, CONFIG, TOUCHDOWN_M)
    b = track_positions(t, z, CONFIG, TOUCHDOWN_M)
    np.testing.assert_array_equal(a.position_m, b.position_m)
    tracker = Tracker(CONFIG, TOUCHDOWN_M)
    streamed = np.array([tracker.step(ti, zi).position_m for ti, zi in zip(t, z)])
    np.testing.assert_array_equal(streamed, a.position_m)


def test_height_and_constant_acceleration():
    t = np.arange(0.0, 40.0, 1.0 / FPS)
    along = -11_000.0 + 90.0 * t - 0.25 * t**2  # decelerating
    truth = np.stack([along, np.zeros_like(t), 500.0 - 4.0 * t], axis=1)
    rng = np.random.default_rng(4)
    z = truth + rng.normal(size=truth.shape) * np.array([20.0, 2.0, 3.0])
    config = CONFIG.model_copy(update={"motion": "constant_acceleration", "process_psd": (0.05, 0.05, 0.05)})
    tracked = track_positions(t, z, config, TOUCHDOWN_M)
    settled = t > 10.0
    assert tracked.position_m.shape == (len(t), 3)
    assert rms(tracked.position_m[settled] - truth[settled]) < rms(z[settled] - truth[settled]) / 3


def test_times_must_be_in_order_and_measurement_table_is_required():
    with pytest.raises(ValueError, match="non-decreasing"):
        track_positions(np.array([0.0, 1.0, 0.5]), np.zeros((3, 2)), CONFIG, TOUCHDOWN_M)
    with pytest.raises(ValueError, match="measurement is None"):
        Tracker(TrackerConfig(), TOUCHDOWN_M)


def test_sigma_table_from_training_metrics_interpolates_between_bin_centres():
    bins = [{"bin_nm": float(e), "n": 10, "along_m_mean": 4.0 * e, "along_m_std": 3.0 * e, "cross_m_mean": 1.0,
             "cross_m_std": 0.0, "euclidean_m_mean": 5.0 * e, "euclidean_m_std": 0.0} for e in (2, 4, 6, 8, 10)]
    bins[2]["along_m_mean"] = float("nan")  # an empty bin takes its neighbour's value
    noise = measurement_noise_from_metrics({"val": {"bins": bins}, "test": {"bins": []}}, scale=1.0)
    assert noise is not None and noise.source == "metrics.val (rms)"
    assert noise.along_sigma_m[0] == pytest.approx(10.0)  # sqrt(8^2 + 6^2)
    assert noise.along_sigma_m[2] in (noise.along_sigma_m[1], noise.along_sigma_m[3])
    assert noise.sigma_m(0.0, 2)[0] == pytest.approx(10.0)  # held below the first centre
    assert noise.sigma_m(2.0, 2)[0] == pytest.approx(15.0)  # half-way between the 1 NM and 3 NM centres
    white = measurement_noise_from_metrics({"val": {"bins": bins}})
    assert white is not None and white.along_sigma_m[0] == pytest.approx(10.0 * WHITE_FRACTION)  # the white part
    assert measurement_noise_from_metrics({"test": {"euclidean_m_mean": 1.0}}) is None
    assert DEFAULT_MEASUREMENT.sigma_m(9.0, 3).shape == (3,)


def test_a_one_view_table_is_read_beside_the_all_frames_one_and_never_below_it():
    def bins(along: float) -> list[dict]:
        return [{"bin_nm": float(e), "n": 10, "along_m_mean": along * e, "along_m_std": 0.0, "cross_m_mean": 1.0,
                 "cross_m_std": 0.0, "euclidean_m_mean": 1.2 * along * e, "euclidean_m_std": 0.0} for e in (2, 4, 6, 8, 10)]
    one_view = bins(30.0)
    one_view[0]["along_m_mean"] = 1.0  # a one-view bin better than all frames is held at the all-frames sigma
    noise = measurement_noise_from_metrics({"val": {"bins": bins(10.0)}, "val_one_view": {"bins": one_view}},
                                           scale=1.0, with_height=True)
    assert noise is not None and noise.has_one_view
    assert noise.one_view_along_sigma_m == (20.0, 120.0, 180.0, 240.0, 300.0)
    assert noise.sigma_m(9.0, 2, views=1)[0] == pytest.approx(300.0)
    assert noise.sigma_m(9.0, 2, views=2)[0] == noise.sigma_m(9.0, 2)[0] == pytest.approx(100.0)
    assert noise.sigma_m(9.0, 3, views=1).shape == (3,)
    full = noise.scaled(2.0, "x2")
    assert full.one_view_along_sigma_m[-1] == pytest.approx(600.0) and full.along_sigma_m[-1] == pytest.approx(200.0)
    plain = measurement_noise_from_metrics({"val": {"bins": bins(10.0)}}, scale=1.0)
    assert plain is not None and not plain.has_one_view
    assert plain.sigma_m(9.0, 2, views=1)[0] == pytest.approx(100.0)  # no one-view table: one sigma for all
    with pytest.raises(ValueError, match="come together"):
        MeasurementNoise(bins_nm=(10.0,), along_sigma_m=(1.0,), cross_sigma_m=(1.0,), one_view_along_sigma_m=(3.0,))


def test_chi2_quantiles_match_tables():
    assert chi2_quantile(0.95, 1) == pytest.approx(3.841, abs=1e-3)
    assert chi2_quantile(0.999, 2) == pytest.approx(-2 * math.log(0.001), abs=1e-6)
    assert chi2_quantile(0.99, 3) == pytest.approx(11.345, abs=1e-3)
    assert chi2_quantile(0.95, 8) == pytest.approx(15.507, abs=1e-3)  # the box EKF's two cameras x 4 box values
    assert chi2_quantile(0.999, 4) == pytest.approx(18.467, abs=1e-3)
    with pytest.raises(ValueError, match="even"):
        chi2_quantile(0.99, 5)
    f, q = motion_model(0.5, 2, (1.0, 2.0))
    assert f.shape == q.shape == (4, 4) and q[1, 1] == pytest.approx(2.0 * 0.5**3 / 3)


def test_agreeing_rejected_estimates_restart_the_track_and_lone_outliers_do_not():
    """A track locked on one trajectory lets go when `restart_after_rejected` estimates in a row agree with each
    other on another one (here: the estimator jumps 1.5 km and stays there); one wild frame is only rejected."""
    t, truth = straight_approach(seconds=10.0)
    z = noisy(truth)
    z[100] += [2000.0, 50.0]  # a lone outlier
    z[150:] += [1500.0, 0.0]  # from here on the estimates agree with each other, not with the track
    tracked = track_positions(t, z, CONFIG, 0.0)
    status = list(tracked.status)
    assert status[100] == "rejected" and status[101] == "tracking"
    k = CONFIG.restart_after_rejected
    assert status[150:150 + k - 1] == ["rejected"] * (k - 1) and status[150 + k - 1] == "restart"
    after = slice(150 + k + 5, None)
    assert np.abs(tracked.position_m[after, 0] - z[after, 0]).max() < 100.0  # follows the new trajectory
    # M of N = 3 of 5: provisional until the third agreeing estimate; a restart from 10 agreeing ones is confirmed
    assert list(tracked.provisional[:3]) == [True, True, False] and not tracked.provisional[3:].any()


def test_m_of_n_initiation_config_is_checked():
    with pytest.raises(ValueError, match="confirm_hits"):
        TrackerConfig(confirm_hits=6, confirm_window=5)


def test_a_lone_false_detection_is_dropped_not_coasted_on():
    """After the aircraft has left the view a detector may report one stray blob: its provisional track counts
    each miss against M of N (3 of 5) and is dropped at the third, while a confirmed track coasts for
    max_coast_s as before."""
    t = np.arange(0.0, 3.0, 1.0 / FPS)
    z = np.full((len(t), 2), np.nan)
    z[10] = [-15_000.0, 300.0]  # one stray estimate, then nothing
    tracked = track_positions(t, z, CONFIG, TOUCHDOWN_M)
    assert list(tracked.status[10:15]) == ["init", "coast", "coast", "lost", "lost"]
    assert np.isnan(tracked.position_m[13:]).all()
    _, truth = straight_approach(3.0)
    confirmed = noisy(truth)
    confirmed[30:] = np.nan  # a confirmed track loses its aircraft: it coasts on for max_coast_s
    coasting = track_positions(t, confirmed, CONFIG, TOUCHDOWN_M)
    assert set(coasting.status[30:30 + int(CONFIG.max_coast_s * FPS) - 1]) == {"coast"}
