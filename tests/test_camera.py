"""Camera model: OpenCV path vs an independent numpy pinhole, sign conventions, round trips, visibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.camera import CameraModel, camera_rotation_from_enu
from towerkit.descriptors import Camera


def make_camera(azimuth=30.0, elevation=2.0, roll=0.0, distortion=(0.0, 0.0, 0.0, 0.0, 0.0), cx=None, cy=None) -> Camera:
    intrinsics = {"width_px": 1920, "height_px": 1080, "fx_px": 2000.0, "fy_px": 2100.0}
    if cx is not None:
        intrinsics.update(cx_px=cx, cy_px=cy)
    return Camera.model_validate({
        "id": "test-cam", "airport": "WSSS", "runway": "02L",
        "position": {"lat_deg": 1.355, "lon_deg": 103.984, "height_m": 24.9},
        "orientation": {"azimuth_deg": azimuth, "elevation_deg": elevation, "roll_deg": roll},
        "intrinsics": intrinsics, "distortion": list(distortion),
    })


def model(wsss, **kwargs) -> CameraModel:
    return CameraModel.from_descriptor(make_camera(**kwargs), wsss)


def numpy_pinhole(camera: CameraModel, enu: np.ndarray) -> np.ndarray:
    """docs/CONVENTIONS.md section 4 written out independently of OpenCV (no distortion)."""
    o = camera.camera.orientation
    a, e, r = map(math.radians, (o.azimuth_deg, o.elevation_deg, o.roll_deg))
    f = np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])
    r0 = np.array([math.cos(a), -math.sin(a), 0.0])
    d0 = np.cross(f, r0)
    right = r0 * math.cos(r) + d0 * math.sin(r)
    down = np.cross(f, right)
    k = camera.camera.intrinsics
    x, y, z = enu @ right, enu @ down, enu @ f
    return np.stack([k.fx_px * x / z + k.cx_px, k.fy_px * y / z + k.cy_px], axis=1)


@settings(max_examples=30, deadline=None)
@given(az=st.floats(0, 359.9), el=st.floats(-20, 20), roll=st.floats(-30, 30), seed=st.integers(0, 1000))
def test_opencv_path_matches_numpy_pinhole(wsss, az, el, roll, seed):
    camera = model(wsss, azimuth=az, elevation=el, roll=roll, cx=900.0, cy=500.0)
    rng = np.random.default_rng(seed)
    cam_points = np.column_stack([rng.uniform(-0.3, 0.3, 20), rng.uniform(-0.2, 0.2, 20), np.ones(20)]) * rng.uniform(100, 20_000, (20, 1))
    enu = cam_points @ camera.rotation  # camera -> ENU
    u, v, z = camera.enu_to_pixel(enu[:, 0], enu[:, 1], enu[:, 2])
    expected = numpy_pinhole(camera, enu)
    assert np.max(np.abs(np.stack([u, v], axis=1) - expected)) < 1e-6
    assert np.allclose(z, cam_points[:, 2])


def test_point_on_optical_axis_lands_on_principal_point(wsss):
    camera = model(wsss, azimuth=207.3, elevation=2.5, roll=12.0, cx=1000.0, cy=600.0, distortion=(-0.1, 0.02, 0.001, 0.0, 0.0))
    forward = camera.rotation[2] * 5_000.0
    u, v, z = camera.enu_to_pixel(*forward)
    assert (float(u), float(v), float(z)) == pytest.approx((1000.0, 600.0, 5000.0), abs=1e-9)


def test_sign_conventions_by_hand(wsss):
    # Azimuth 90 looks east: a point north of the axis (to the left) has u < cx; higher points have v < cy.
    camera = model(wsss, azimuth=90.0, elevation=0.0)
    u, v, _ = camera.enu_to_pixel(1000.0, 100.0, 0.0)
    assert float(u) == pytest.approx(959.5 - 2000.0 * 0.1) and float(v) == pytest.approx(539.5)
    u, v, _ = camera.enu_to_pixel(1000.0, 0.0, 50.0)
    assert float(v) == pytest.approx(539.5 - 2100.0 * 0.05)
    # Elevation 10 deg: a point on the horizon ahead appears below the centre by fy * tan(10 deg).
    camera = model(wsss, azimuth=0.0, elevation=10.0)
    u, v, _ = camera.enu_to_pixel(0.0, 1000.0, 0.0)
    assert float(v) == pytest.approx(539.5 + 2100.0 * math.tan(math.radians(10.0)))
    # Positive roll turns the camera clockwise seen from behind: the scene turns anticlockwise in the image,
    # so a point to the right of the axis moves up (v decreases).
    camera = model(wsss, azimuth=0.0, elevation=0.0, roll=10.0)
    u, v, _ = camera.enu_to_pixel(100.0, 1000.0, 0.0)
    assert float(v) < 539.5 and float(u) > 959.5


def test_rotation_is_orthonormal():
    r = camera_rotation_from_enu(207.3, 2.5, 5.0)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)


@settings(max_examples=30, deadline=None)
@given(u=st.floats(0, 1919), v=st.floats(0, 1079))
def test_pixel_ray_pixel_round_trip_with_distortion(wsss, u, v):
    camera = model(wsss, azimuth=207.3, elevation=2.5, roll=3.0, distortion=(-0.05, 0.01, 0.0005, -0.0003, 0.0))
    ray = camera.pixel_to_ray_enu(u, v)
    assert np.isclose(np.linalg.norm(ray), 1.0)
    u2, v2, z = camera.ray_enu_to_pixel(ray)
    assert abs(float(u2[0]) - u) < 1e-3 and abs(float(v2[0]) - v) < 1e-3 and float(z[0]) > 0


def test_geodetic_projection_uses_ellipsoidal_camera_height(wsss, registry):
    camera = CameraModel.from_descriptor(registry.camera("wsss-cam1"), wsss)
    assert camera.origin[2] == pytest.approx(24.9 + wsss.geoid_undulation_m)
    # The camera's own position projected along its axis: a point 1 km ahead lands on the principal point.
    from towerkit.geo import enu_to_geodetic

    ahead = enu_to_geodetic(*(camera.rotation[2] * 1000.0), camera.origin)
    u, v, z = camera.geodetic_to_pixel(*ahead)
    assert float(u) == pytest.approx(959.5, abs=1e-6) and float(v) == pytest.approx(539.5, abs=1e-6)


def test_visibility(wsss):
    camera = model(wsss, azimuth=0.0, elevation=0.0)
    u, v, z = camera.enu_to_pixel(np.array([0.0, 0.0, 2000.0]), np.array([1000.0, -1000.0, 1000.0]), np.zeros(3))
    assert camera.is_visible(u, v, z).tolist() == [True, False, False]
