"""The fixed-lag smoother over the track filter: the batch least-squares answer of the linear model, lower error
than the filter, a truly fixed lag (later frames change nothing), live estimates untouched, segments kept apart."""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.track import MeasurementNoise, Tracker, TrackerConfig, track_positions
from towerkit.track.kalman import motion_model
from towerkit.track.smoother import FixedLagSmoother, smooth_positions

from .test_track import CONFIG, FPS, TOUCHDOWN_M, noisy, rms, straight_approach


def _batch_map(t: np.ndarray, z: np.ndarray, config: TrackerConfig) -> np.ndarray:
    """The joint MAP of every state given every measurement for the filter's own linear model (its start: the first
    measurement as the position mean, the velocity prior; then F, Q and R), solved as one dense least squares."""
    d, k = z.shape[1], 2 * z.shape[1]
    n = len(t)
    assert config.measurement is not None
    sigma = np.array([config.measurement.along_sigma_m[0], config.measurement.cross_sigma_m[0]])[:d]
    rows, rhs = [], []

    def add(block_of: dict[int, np.ndarray], target: np.ndarray, cov: np.ndarray) -> None:
        w = np.linalg.cholesky(np.linalg.inv(cov)).T  # whitening: w^T w = cov^-1
        row = np.zeros((len(target), n * k))
        for i, block in block_of.items():
            row[:, i * k:(i + 1) * k] = block
        rows.append(w @ row)
        rhs.append(w @ target)

    m0 = np.concatenate([z[0], np.asarray(config.initial_velocity_mps[:d])])
    p0 = np.diag(np.concatenate([sigma**2, np.square(config.initial_velocity_sigma_mps[:d])]))
    add({0: np.eye(k)}, m0, p0)
    h = np.hstack([np.eye(d), np.zeros((d, d))])
    for i in range(1, n):
        f, q = motion_model(t[i] - t[i - 1], 2, config.process_psd[:d])
        add({i: np.eye(k), i - 1: -f}, np.zeros(k), q)
        add({i: h}, z[i], np.diag(sigma**2))
    solution = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    return solution.reshape(n, k)[:, :d]


def test_with_a_lag_longer_than_the_approach_it_is_the_batch_least_squares_answer():
    t, truth = straight_approach(seconds=2.0)
    z = noisy(truth, seed=3)
    smoothed = smooth_positions(t, z, CONFIG, TOUCHDOWN_M, lag_s=10.0)
    assert set(smoothed.status) <= {"init", "tracking"}  # nothing gated: the linear model throughout
    np.testing.assert_allclose(smoothed.position_m, _batch_map(t, z, CONFIG), atol=1e-6)


def test_smoothing_beats_the_causal_filter_and_leaves_its_live_estimates_alone():
    t, truth = straight_approach(seconds=40.0)
    z = noisy(truth, seed=1)
    filtered = track_positions(t, z, CONFIG, TOUCHDOWN_M)
    smoothed = smooth_positions(t, z, CONFIG, TOUCHDOWN_M, lag_s=2.0)
    settled = t > 5.0
    assert rms(smoothed.position_m[settled] - truth[settled]) < 0.8 * rms(filtered.position_m[settled] - truth[settled])
    np.testing.assert_array_equal(smoothed.status, filtered.status)
    live = FixedLagSmoother(Tracker(CONFIG, TOUCHDOWN_M), lag_s=2.0)
    steps = np.array([live.step(ti, zi).position_m for ti, zi in zip(t, z)])
    np.testing.assert_array_equal(steps, filtered.position_m)
    # the last frame has nothing after it: its smoothed estimate is the filtered one
    np.testing.assert_allclose(smoothed.position_m[-1], filtered.position_m[-1])


def test_the_lag_is_fixed_frames_more_than_the_lag_later_change_nothing():
    t, truth = straight_approach(seconds=20.0)
    z = noisy(truth, seed=2)
    lag = 1.5
    whole = smooth_positions(t, z, CONFIG, TOUCHDOWN_M, lag)
    cut = int(12.0 * FPS)
    smoother = FixedLagSmoother(Tracker(CONFIG, TOUCHDOWN_M), lag)
    given: dict[int, np.ndarray] = {}
    for ti, zi in zip(t[:cut], z[:cut]):
        smoother.step(ti, zi)
        given.update({i: e.position_m for i, e, _ in smoother.ready()})
    assert given and max(given) == np.flatnonzero(t <= t[cut - 1] - lag)[-1]
    for i, position in given.items():
        np.testing.assert_array_equal(position, whole.position_m[i])


def test_segments_are_smoothed_apart_across_a_lost_track():
    t, truth = straight_approach(seconds=20.0)
    z = noisy(truth, seed=4)
    z[300:400] = np.nan  # 3.3 s without estimates: longer than max_coast_s, the track is dropped and restarts
    filtered = track_positions(t, z, CONFIG, TOUCHDOWN_M)
    smoothed = smooth_positions(t, z, CONFIG, TOUCHDOWN_M, lag_s=5.0)
    np.testing.assert_array_equal(smoothed.status, filtered.status)
    restart = np.flatnonzero(filtered.status == "init")[-1]
    assert restart >= 400
    lost = filtered.status == "lost"
    assert lost.any() and np.isnan(smoothed.position_m[lost]).all()
    # the frame before the gap is smoothed over its own segment only: as if the later segment never existed
    alone = smooth_positions(t[:restart], z[:restart], CONFIG, TOUCHDOWN_M, lag_s=5.0)
    np.testing.assert_allclose(smoothed.position_m[:restart], alone.position_m, equal_nan=True)


def test_a_lag_must_be_positive():
    with pytest.raises(ValueError, match="lag"):
        FixedLagSmoother(Tracker(CONFIG, TOUCHDOWN_M), 0.0)
