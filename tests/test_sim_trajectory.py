"""Approach trajectories: the done-when properties (TCH over the threshold, localizer by 2 NM, monotonic along-track,
level segment), smoothness, attitude against independent recomputations, and configuration errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from towerkit.descriptors import Ils
from towerkit.errors import DataError
from pyproj import Geod

from towerkit.geo import METRES_PER_FT, METRES_PER_NM, RunwayFrame
from towerkit.sim.flight.aircraft import KNOTS_PER_MPS, aircraft_type
from towerkit.sim.flight.profile import vertical_profile
from towerkit.sim.flight.trajectory import ApproachConfig, Trajectory, simulate_approach

from .sim_helpers import calm_intercept, without_fixes

CONFIG = calm_intercept(approach_speed_offset_kt=(0.0, 5.0))
RUNWAYS = [("WSSS", "02L"), ("WSSS", "20R"), ("WSSS", "02C"), ("EGLL", "27R"), ("EGLL", "09L")]
_CACHE: dict[tuple[str, str, int], Trajectory] = {}


def fly(registry, icao: str, runway: str, seed: int) -> Trajectory:
    key = (icao, runway, seed)
    if key not in _CACHE:
        _CACHE[key] = simulate_approach(registry.airport(icao), runway, CONFIG, np.random.default_rng(seed))
    return _CACHE[key]


seeds = st.integers(0, 2**32 - 1)
runways = st.sampled_from(RUNWAYS)
PROPERTY = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@PROPERTY
@given(runways, seeds)
def test_every_approach_ends_at_tch_over_the_threshold(registry, where, seed):
    icao, runway = where
    t = fly(registry, icao, runway, seed)
    tch = registry.airport(icao).runway(runway).ils.tch_m
    step = t.gs_mps[-1] / CONFIG.fps
    assert -step - 1e-6 <= t.along_m[-1] <= 0.0  # the last sample before the threshold
    assert abs(t.up_m[-1] - tch) <= 2.0
    assert abs(t.cross_m[-1]) <= 2.0


@PROPERTY
@given(runways, seeds)
def test_along_track_is_monotonic_and_the_localizer_is_captured_by_2_nm(registry, where, seed):
    t = fly(registry, *where, seed)
    assert np.all(np.diff(t.along_m) > 0.0)
    at_2nm = int(np.argmin(np.abs(t.dtt_nm - 2.0)))
    assert abs(t.dtt_nm[at_2nm] - 2.0) < 0.01
    assert np.all(np.abs(t.cross_m[at_2nm:]) < 15.0)
    assert t.dtt_nm[0] == pytest.approx(CONFIG.start_dtt_nm, abs=1e-9)
    assert CONFIG.start_cross_m[0] - CONFIG.lateral_wander_m <= t.cross_m[0] <= CONFIG.start_cross_m[1] + CONFIG.lateral_wander_m


@PROPERTY
@given(seeds)
def test_wsss_02l_level_segment_holds_the_fix_altitude_within_10_ft(registry, seed):
    wsss = registry.airport("WSSS")
    t = fly(registry, "WSSS", "02L", seed)
    fap = max((f for f in wsss.runway("02L").approach if f.kind == "at"), key=lambda f: f.distance_nm)
    profile = vertical_profile(RunwayFrame.of(wsss, "02L"), CONFIG.default_intercept_nm, CONFIG.glide_slope_transition_m)
    # Longest possible altitude capture: largest offset at the fastest start speed, at the vertical speed limit.
    offset = max(abs(v) for v in CONFIG.start_altitude_offset_m)
    capture = max(CONFIG.min_altitude_capture_m, 1.875 * offset * CONFIG.start_speed_kt[1] / KNOTS_PER_MPS / CONFIG.max_vertical_speed_mps)
    level = (t.along_m >= t.along_m[0] + capture) & (t.along_m <= profile.level_end_along_m)
    assert level.sum() > 10 * CONFIG.fps  # at least 10 s of level flight
    altitude_ft = t.h_msl_m[level] / METRES_PER_FT
    assert np.all(np.abs(altitude_ft - fap.altitude_ft) <= 10.0)
    # The glide path is captured from below: before the intercept the aircraft is never above it.
    frame = RunwayFrame.of(wsss, "02L")
    after_capture = t.along_m >= t.along_m[0] + capture
    assert np.all(t.up_m[after_capture] <= frame.glide_path_up_m(t.along_m[after_capture]) + CONFIG.vertical_wander_m + 1e-6)
    # ... and it descends: at 4 NM it is on the glide path within the wander.
    at_4nm = int(np.argmin(np.abs(t.dtt_nm - 4.0)))
    assert abs(t.up_m[at_4nm] - frame.glide_path_up_m(t.along_m[at_4nm])) <= CONFIG.vertical_wander_m + 1e-6


@PROPERTY
@given(runways, seeds)
def test_motion_is_smooth_and_banks_in_turns(registry, where, seed):
    t = fly(registry, *where, seed)
    dt = 1.0 / CONFIG.fps
    np.testing.assert_allclose(np.diff(t.t_s), dt, rtol=1e-9)
    lateral_accel = np.diff(t.cross_m, 2) / dt**2
    vertical_accel = np.diff(t.up_m, 2) / dt**2
    # 0.25 g: the altitude capture of an intercept that starts up to 60 m off the FAP altitude pushes over at up to
    # 0.20 g for a few seconds (EGLL 27R, seed 8705: 0.2014 g at 9.2 NM, found by hypothesis against 0.2 g)
    assert np.abs(lateral_accel).max() < 0.5 * 9.81 and np.abs(vertical_accel).max() < 0.25 * 9.81
    assert np.abs(np.diff(t.bank_deg)).max() <= (CONFIG.max_roll_rate_deg_s + 2.0) * dt
    assert np.abs(t.bank_deg).max() <= CONFIG.max_bank_deg + 2.0
    assert np.abs(np.diff(t.pitch_deg)).max() < 0.1
    speed = np.diff(t.along_m) / dt
    assert np.abs(np.diff(speed)).max() / dt < 1.0  # no speed jumps (decelerations well under 1 m/s^2)


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seeds)
def test_geodetic_columns_agree_with_the_runway_frame_and_speeds(registry, seed):
    egll = registry.airport("EGLL")
    t = fly(registry, "EGLL", "27R", seed)
    frame = RunwayFrame.of(egll, "27R")
    along, cross, up = frame.geodetic_to_runway(t.lat_deg, t.lon_deg, t.h_ell_m)
    np.testing.assert_allclose(along, t.along_m, atol=1e-6)
    np.testing.assert_allclose(cross, t.cross_m, atol=1e-6)
    np.testing.assert_allclose(up, t.up_m, atol=1e-6)
    np.testing.assert_allclose(t.h_msl_m, t.h_ell_m - egll.geoid_undulation_m, atol=1e-9)
    np.testing.assert_allclose(t.dtt_nm, frame.distance_to_touchdown_nm(t.along_m), atol=1e-12)
    start_kt, end_kt = t.gs_mps[0] * KNOTS_PER_MPS, t.gs_mps[-1] * KNOTS_PER_MPS
    assert CONFIG.start_speed_kt[0] - 1.0 <= start_kt <= CONFIG.start_speed_kt[1] + 1.0
    v_app = aircraft_type(CONFIG.aircraft).approach_speed_kt
    assert v_app + CONFIG.approach_speed_offset_kt[0] - 0.5 <= end_kt <= v_app + CONFIG.approach_speed_offset_kt[1] + 0.5


def test_attitude_matches_an_independent_geodesic_recomputation(registry):
    """Track from pyproj.Geod between neighbouring samples (true north at the aircraft, grid convergence included),
    bank from its rate, pitch = flight path angle + angle of attack on the glide path."""
    egll = registry.airport("EGLL")
    t = fly(registry, "EGLL", "27R", 7)
    azimuth, _, _ = Geod(ellps="WGS84").inv(t.lon_deg[:-2], t.lat_deg[:-2], t.lon_deg[2:], t.lat_deg[2:])
    gap = (t.track_deg[1:-1] - azimuth + 180.0) % 360.0 - 180.0
    assert np.abs(gap).max() < 0.01
    # 18 km west of the threshold at 51.5 N the centreline's true azimuth differs from the course by the convergence.
    convergence = (t.track_deg[0] - egll.runway("27R").course_deg + 180) % 360 - 180
    assert 0.05 < abs(convergence) < 0.2
    rate = np.gradient(np.unwrap(np.radians(azimuth)), 1.0 / CONFIG.fps)
    bank = np.degrees(np.arctan(t.gs_mps[1:-1] * rate / 9.80665))
    assert np.abs(bank[5:-5] - t.bank_deg[1:-1][5:-5]).max() < 0.2
    aoa = aircraft_type(CONFIG.aircraft).angle_of_attack_deg
    glide = egll.runway("27R").ils.glide_slope_deg
    # At the threshold the wander has faded and the speed is the approach speed (+ up to 5 kt): pitch ~ aoa - 3.
    assert t.pitch_deg[-1] == pytest.approx(aoa - glide, abs=0.4)
    assert np.all(np.abs(t.track_deg[-30:] - egll.runway("27R").course_deg) < 0.2)


def test_same_seed_same_trajectory_and_arrays_are_read_only(wsss):
    a = simulate_approach(wsss, "02L", CONFIG, np.random.default_rng(42))
    b = simulate_approach(wsss, "02L", CONFIG, np.random.default_rng(42))
    c = simulate_approach(wsss, "02L", CONFIG, np.random.default_rng(43))
    for name, value in a.columns().items():
        np.testing.assert_array_equal(value, getattr(b, name))
        assert not value.flags.writeable
    assert not np.array_equal(a.cross_m[:10], c.cross_m[:10])
    head = a.slice(0, 30)
    assert len(head) == 30 and head.t_s[-1] == pytest.approx(29 / 30) and len(a) > 5000
    with pytest.raises(DataError, match="differ in length"):
        Trajectory(**{**a.columns(), "t_s": a.t_s[:-1]})


def test_runway_without_fixes_uses_the_default_intercept(wsss):
    airport = without_fixes(wsss, "02L")
    t = simulate_approach(airport, "02L", CONFIG, np.random.default_rng(0))
    frame = RunwayFrame.of(airport, "02L")
    level = frame.glide_path_up_m(-CONFIG.default_intercept_nm * METRES_PER_NM)
    middle = (t.dtt_nm > 7.5) & (t.dtt_nm < 8.5)  # after the altitude capture, before the descent
    assert middle.sum() > 300 and np.all(np.abs(t.up_m[middle] - level) <= CONFIG.vertical_wander_m + 1e-6)
    assert abs(t.up_m[-1] - frame.runway.ils.tch_m) < 2.0


def test_configuration_errors_say_what_is_wrong(wsss):
    with pytest.raises(ValidationError, match="low <= high"):
        ApproachConfig(start_cross_m=(100.0, -100.0))
    with pytest.raises(ValidationError, match="decel_end_dtt_nm"):
        ApproachConfig(decel_start_dtt_nm=3.0, decel_end_dtt_nm=4.0)
    with pytest.raises(ValidationError, match="extra"):
        ApproachConfig(start_dtt=10)  # type: ignore[call-arg]
    low_fix = wsss.runway("02L").approach[1].model_copy(update={"altitude_ft": 40.0})
    runway = wsss.runway("02L").model_copy(update={"approach": (low_fix,)})
    airport = wsss.model_copy(update={"runways": (runway, *wsss.runways[1:])})
    with pytest.raises(DataError, match="not above the threshold crossing height"):
        simulate_approach(airport, "02L", CONFIG, np.random.default_rng(0))
    steep = wsss.runway("02L").model_copy(update={"ils": Ils(glide_slope_deg=2.0, tch_m=40.0)})  # touchdown 0.62 NM in
    airport = wsss.model_copy(update={"runways": (steep, *wsss.runways[1:])})
    with pytest.raises(DataError, match="not before the threshold"):
        simulate_approach(airport, "02L", ApproachConfig(start_dtt_nm=0.55), np.random.default_rng(0))
    with pytest.raises(DataError, match="unknown aircraft type"):
        simulate_approach(wsss, "02L", ApproachConfig(aircraft="ZZZZ"), np.random.default_rng(0))


def test_wide_body_flies_its_own_approach_speed(wsss):
    config = calm_intercept(aircraft="B77W")
    t = simulate_approach(wsss, "02L", config, np.random.default_rng(5))
    assert t.gs_mps[-1] * KNOTS_PER_MPS == pytest.approx(aircraft_type("B77W").approach_speed_kt, abs=0.05)
    assert math.isclose(t.up_m[-1], wsss.runway("02L").ils.tch_m, abs_tol=2.0)
