"""Derived track quantities: glide-path deviation on, above and below the ICAO path (earth curvature included),
speeds in the units controllers read, time to threshold, and sigmas that follow the covariance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from towerkit.track.derived import EARTH_RADIUS_M, DerivedQuantities


@pytest.fixture()
def frame(wsss):
    from towerkit.geo import RunwayFrame

    return RunwayFrame.of(wsss, "02L")


@pytest.fixture()
def derived(frame):
    return DerivedQuantities(frame, dims=3)


def _state(derived: DerivedQuantities, distance_m: float, above_m: float = 0.0, speed=(75.0, 0.0, -3.9)) -> np.ndarray:
    """A state `distance_m` before the glide-path intercept point, `above_m` above the (curved-earth) path."""
    theta = derived.theta_rad
    up = distance_m * math.tan(theta) + distance_m**2 / (2.0 * EARTH_RADIUS_M) + above_m
    return np.array([derived.gpip_along_m - distance_m, 0.0, up, *speed])


def test_on_the_path_there_is_no_deviation_and_one_dot_is_twelve_percent_of_the_angle(derived):
    p = np.diag([25.0, 1.0, 4.0, 1.0, 0.25, 0.25])
    for distance in (3_000.0, 18_000.0):
        q = derived.of(_state(derived, distance), p)
        assert q.glide_path_deviation_ft == pytest.approx(0.0, abs=1e-6)
        assert q.glide_path_deviation_dots == pytest.approx(0.0, abs=1e-6)
    distance = 10_000.0
    one_dot = distance * (math.tan(derived.theta_rad * 1.12) - math.tan(derived.theta_rad))
    q = derived.of(_state(derived, distance, above_m=one_dot), p)
    assert q.glide_path_deviation_dots == pytest.approx(1.0, rel=2e-3)
    assert q.glide_path_deviation_ft == pytest.approx(one_dot / 0.3048, rel=1e-9)
    assert derived.of(_state(derived, distance, above_m=-30.0), p).glide_path_deviation_ft < 0.0  # below: negative


def test_speeds_time_to_threshold_and_their_sigmas(derived, frame):
    p = np.diag([25.0, 1.0, 4.0, 1.0, 0.25, 0.25])
    x = _state(derived, 9_000.0)
    q = derived.of(x, p)
    assert q.ground_speed_kt == pytest.approx(75.0 * 3600 / 1852)
    assert q.vertical_speed_fpm == pytest.approx(-3.9 / 0.3048 * 60)
    assert q.time_to_threshold_s == pytest.approx(-x[0] / 75.0)
    assert q.ground_speed_sigma_kt == pytest.approx(1.0 * 3600 / 1852, rel=1e-4)  # along-track speed sigma 1 m/s
    # time to threshold: (sigma_along / v)^2 + (t sigma_v / v)^2
    t = -x[0] / 75.0
    assert q.time_to_threshold_sigma_s == pytest.approx(math.hypot(5.0 / 75.0, t * 1.0 / 75.0), rel=1e-4)
    tighter = derived.of(x, p / 4.0)
    assert tighter.glide_path_deviation_sigma_ft == pytest.approx(q.glide_path_deviation_sigma_ft / 2.0, rel=1e-4)
    # a state that is not closing on the threshold has no time to it; a 2-D track has no vertical quantities
    assert derived.of(np.array([-5000.0, 0.0, 300.0, -10.0, 0.0, 0.0]), p).time_to_threshold_s is None
    q2 = DerivedQuantities(frame, dims=2).of(np.array([-5000.0, 3.0, 75.0, 0.0]), np.eye(4))
    assert q2.vertical_speed_fpm is None and q2.glide_path_deviation_ft is None and q2.cross_track_m == 3.0
