"""Geodesy: round trips through pyproj frames, the runway frame's axes and distances, curvature."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.geo import (
    RunwayFrame,
    ecef_to_enu_rotation,
    ecef_to_geodetic,
    enu_to_geodetic,
    geodesic_inverse,
    geodetic_to_ecef,
    geodetic_to_enu,
)

lat = st.floats(-80, 80)
lon = st.floats(-179, 179)
offset = st.floats(-25_000, 25_000)


@settings(max_examples=60, deadline=None)
@given(lat0=lat, lon0=lon, h0=st.floats(-100, 3000), e=offset, n=offset, u=st.floats(-500, 3000))
def test_enu_round_trip_within_a_millimetre_at_25_km(lat0, lon0, h0, e, n, u):
    origin = (lat0, lon0, h0)
    la, lo, h = enu_to_geodetic(e, n, u, origin)
    e2, n2, u2 = geodetic_to_enu(la, lo, h, origin)
    assert max(abs(e2 - e), abs(n2 - n), abs(u2 - u)) < 1e-3


@settings(max_examples=40, deadline=None)
@given(la=lat, lo=lon, h=st.floats(-100, 10_000))
def test_ecef_round_trip(la, lo, h):
    x, y, z = geodetic_to_ecef(la, lo, h)
    la2, lo2, h2 = ecef_to_geodetic(x, y, z)
    assert abs(la2 - la) < 1e-9 and abs(lo2 - lo) < 1e-9 and abs(h2 - h) < 1e-4


def test_enu_axes_point_east_north_up():
    origin = (1.35, 103.98, 10.0)
    la, lo, h = enu_to_geodetic(1000.0, 0.0, 0.0, origin)
    assert lo > 103.98 and abs(la - 1.35) < 1e-6
    la, lo, h = enu_to_geodetic(0.0, 1000.0, 0.0, origin)
    assert la > 1.35 and abs(lo - 103.98) < 1e-6


def test_curvature_drop_at_ten_nm():
    """A point 10 NM away at the origin's ellipsoidal height lies ~27 m below the local horizontal plane."""
    origin = (1.35, 103.98, 10.0)
    frame_point = enu_to_geodetic(18_520.0, 0.0, 0.0, origin)
    _, _, u = geodetic_to_enu(frame_point[0], frame_point[1], origin[2], origin)
    assert -28.5 < float(u) < -25.5


def test_rotation_matrix_agrees_with_pyproj():
    origin = (51.47, -0.45, 30.0)
    rotation = ecef_to_enu_rotation(origin[0], origin[1])
    x0 = np.array(geodetic_to_ecef(*origin), float)
    la, lo, h = enu_to_geodetic(3.0, -4.0, 5.0, origin)
    x1 = np.array(geodetic_to_ecef(la, lo, h), float)
    assert np.allclose(rotation @ (x1 - x0), [3.0, -4.0, 5.0], atol=1e-6)


def test_runway_frame_axes_and_touchdown(wsss):
    frame = RunwayFrame.of(wsss, "02L")
    assert frame.touchdown_along_m == 15.0 / math.tan(math.radians(3.0))
    # 1 km down the landing course: along +1000, cross 0; the geodesic azimuth equals the course.
    la, lo, h = frame.runway_to_geodetic(1000.0, 0.0, 0.0)
    azimuth, distance = geodesic_inverse(frame.threshold_lat_deg, frame.threshold_lon_deg, la, lo)
    assert abs(float(distance) - 1000.0) < 1e-6 and abs(float(azimuth) - 23.02) < 1e-6
    # right of the landing direction = course + 90
    la, lo, _ = frame.runway_to_geodetic(0.0, 500.0, 0.0)
    azimuth, distance = geodesic_inverse(frame.threshold_lat_deg, frame.threshold_lon_deg, la, lo)
    assert abs(float(azimuth) - 113.02) < 1e-6 and abs(float(distance) - 500.0) < 1e-6
    assert float(h) == frame.threshold_h_ell_m
    assert float(frame.distance_to_touchdown_nm(frame.along_for_touchdown_distance_m(7.5))) == 7.5


@settings(max_examples=40, deadline=None)
@given(along=st.floats(-25_000, 4_000), cross=st.floats(-3_000, 3_000), up=st.floats(0, 2_000))
def test_runway_frame_round_trip(wsss, along, cross, up):
    frame = RunwayFrame.of(wsss, "02L")
    a2, c2, u2 = frame.geodetic_to_runway(*frame.runway_to_geodetic(along, cross, up))
    # 1e-6 m everywhere except within ~0.1 mm of the threshold itself, where PROJ's aeqd inverse snaps points to
    # its origin (along 0, cross 1e-4 comes back as 0, 0): the contract is sub-millimetre.
    assert max(abs(a2 - along), abs(c2 - cross), abs(u2 - up)) < (1e-6 if abs(along) + abs(cross) > 1e-2 else 1e-3)


def test_runway_frame_is_vectorised(wsss):
    frame = RunwayFrame.of(wsss, "02L")
    along = np.linspace(-18_520, 0, 7)
    lat_deg, lon_deg, h = frame.runway_to_geodetic(along, np.zeros(7), np.full(7, 100.0))
    assert lat_deg.shape == (7,)
    assert np.allclose(frame.geodetic_to_runway(lat_deg, lon_deg, h)[0], along, atol=1e-6)
