"""The posterior Cramer-Rao bound over time: the closed form of a line fit, never above the per-frame bound, causal,
and the motion spectral density measured from trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.detect.noise import NoiseConfig
from towerkit.evaluate.bound import cramer_rao_bound
from towerkit.evaluate.posterior_bound import (
    MIN_PSD, motion_psd_from_trajectories, posterior_bound_bins, posterior_covariance,
)
from towerkit.camera.box_projection import Attitude

from .evaluate_helpers import projector, wsss_geometry


def test_without_process_noise_the_bound_is_the_line_fit_of_all_frames_so_far():
    n, sigma = 40, 3.0
    info = np.tile(np.eye(3) / sigma**2, (n, 1, 1))
    t = np.arange(n, dtype=float)
    cov = posterior_covariance(t, np.zeros(n, int), info, (1e-12,) * 3, (1e6,) * 3)
    k = np.arange(1, n + 1)
    # least squares of a straight line through k equally spaced points: variance of its value at the last point
    line_fit_end = sigma**2 * 2.0 * (2.0 * k - 1.0) / (k * (k + 1.0))
    assert cov[1:, 0, 0] == pytest.approx(line_fit_end[1:], rel=1e-4)
    assert cov[0, 0, 0] == pytest.approx(sigma**2, rel=1e-6)  # one frame: the per-frame bound


def _approach_bound(n: int = 60):
    g = wsss_geometry()
    t = np.arange(n) / 30.0
    along = g.frame.along_for_touchdown_distance_m(np.full(n, 6.0)) + 75.0 * t
    pos = np.stack([along, np.zeros(n), g.profile_up_m(along)], axis=1)
    att = Attitude.constant(n, g.frame.runway.course_deg, g.assumed_pitch_deg)
    p = projector()
    return t, cramer_rao_bound(p, pos, att, p.boxes(pos, att), np.ones((n, 2), bool), NoiseConfig())


def test_the_bound_over_time_is_below_the_per_frame_bound_and_falls_as_frames_add_up():
    t, frame = _approach_bound()
    cov = posterior_covariance(t, np.zeros(len(t), int), frame.information_m2inv, (1.0, 0.1, 0.1), (25.0, 10.0, 5.0))
    horizontal = cov[:, 0, 0] + cov[:, 1, 1]
    assert (horizontal <= frame.horizontal_var_m2 * (1 + 1e-9)).all()
    assert horizontal[-1] < 0.2 * frame.horizontal_var_m2[-1]
    assert (np.diff(horizontal[5:]) < 0).all()
    # more process noise: less to gain from the past
    loose = posterior_covariance(t, np.zeros(len(t), int), frame.information_m2inv, (250.0, 2.0, 1.0), (25.0, 10.0, 5.0))
    assert loose[-1, 0, 0] > cov[-1, 0, 0]


def test_the_bound_is_causal_and_restarts_per_approach():
    t, frame = _approach_bound()
    info, args = frame.information_m2inv, ((1.0, 0.1, 0.1), (25.0, 10.0, 5.0))
    whole = posterior_covariance(t, np.zeros(len(t), int), info, *args)
    first = posterior_covariance(t[:30], np.zeros(30, int), info[:30], *args)
    np.testing.assert_allclose(first, whole[:30], rtol=1e-9)
    # two approaches interleaved in the input: each is bounded on its own frames
    ids = np.array([0, 1] * 30)
    mixed = posterior_covariance(np.repeat(t[:30], 2), ids, np.repeat(info[:30], 2, axis=0), *args)
    np.testing.assert_allclose(mixed[ids == 1], first, rtol=1e-9)
    bins = posterior_bound_bins(frame, t, np.zeros(len(t), int), np.full(len(t), 6.0), *args)
    assert [b.n for b in bins] == [0, 0, len(t), 0, 0]
    assert bins[2].expected_euclidean_m is not None and bins[2].horizontal_rms_profile_m is None


def test_the_spectral_density_of_a_random_walk_velocity_is_recovered():
    rng = np.random.default_rng(5)
    dt, q = 1.0 / 30.0, np.array([0.5, 0.05, 0.02])
    n = 30 * 600
    velocity = np.array([75.0, 0.0, -3.5]) + np.cumsum(rng.normal(0.0, np.sqrt(q * dt), (n, 3)), axis=0)
    positions = np.cumsum(velocity * dt, axis=0)
    t = np.arange(n) * dt
    measured = motion_psd_from_trajectories(t, positions, np.zeros(n, int))
    assert measured == pytest.approx(q, rel=0.2)
    straight = motion_psd_from_trajectories(t, np.outer(t, [75.0, 0.0, -3.5]), np.zeros(n, int))
    assert straight == pytest.approx((MIN_PSD,) * 3)
    with pytest.raises(ValueError, match="long enough"):
        motion_psd_from_trajectories(t[:20], positions[:20], np.zeros(20, int))
