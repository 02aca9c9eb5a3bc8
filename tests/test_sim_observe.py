"""Observed boxes: the fast 4-point path equals projecting every mesh vertex through OpenCV, and both equal an
independent per-point pyproj route; visibility rules; the numpy lens model against cv2.projectPoints."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.camera import CameraModel
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.sim.observation.observe import boxes_from_pixels, camera_poses, lens_pixels, observe_boxes, project_shape
from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach

from .sim_helpers import independent_boxes

B738 = aircraft_type("B738")


@pytest.fixture(scope="module")
def approach(wsss):
    return simulate_approach(wsss, "02L", ApproachConfig(), np.random.default_rng(11))


@pytest.fixture(scope="module")
def egll_approach(registry):
    return simulate_approach(registry.airport("EGLL"), "27R", ApproachConfig(aircraft="A359"), np.random.default_rng(2))


def sample(trajectory, count: int):
    """`count` samples spread over the whole approach (10 NM to the threshold)."""
    return trajectory.slice(0, None, max(1, len(trajectory) // count))


@pytest.mark.parametrize(("icao", "camera_id"), [("WSSS", "wsss-cam1"), ("WSSS", "wsss-cam2"), ("EGLL", "egll-cam1")])
def test_four_point_boxes_equal_all_vertex_boxes(registry, approach, egll_approach, icao, camera_id):
    camera = CameraModel.from_descriptor(registry.camera(camera_id), registry.airport(icao))
    trajectory = sample(approach if icao == "WSSS" else egll_approach, 150)
    aircraft = B738 if icao == "WSSS" else aircraft_type("A359")
    boxes, visible = observe_boxes(trajectory, camera, aircraft)
    centres, rotations = camera_poses(trajectory, camera)
    vertices, _ = aircraft.mesh()
    reference, reference_visible = boxes_from_pixels(*project_shape(centres, rotations, vertices, camera), camera)
    np.testing.assert_allclose(boxes, reference, atol=1e-9)
    np.testing.assert_array_equal(visible, reference_visible)
    assert visible.mean() > 0.9


@pytest.mark.parametrize(("icao", "camera_id"), [("WSSS", "wsss-cam1"), ("EGLL", "egll-cam1")])
def test_boxes_match_an_independent_pyproj_route(registry, approach, egll_approach, icao, camera_id):
    camera = CameraModel.from_descriptor(registry.camera(camera_id), registry.airport(icao))
    t = sample(approach if icao == "WSSS" else egll_approach, 40)
    aircraft = B738 if icao == "WSSS" else aircraft_type("A359")
    boxes, _ = observe_boxes(t, camera, aircraft)
    expected = independent_boxes(t.lat_deg, t.lon_deg, t.h_ell_m, t.heading_deg, t.pitch_deg, t.bank_deg,
                                 np.asarray(aircraft.mesh()[0]), camera)
    np.testing.assert_allclose(boxes, expected, atol=1e-6)


def test_box_width_is_the_span_over_the_range_at_10_nm(registry, approach, wsss):
    """Seen almost head-on, the box is as wide as the wing span (plus a little sweep and dihedral) at that range."""
    camera = CameraModel.from_descriptor(registry.camera("wsss-cam1"), wsss)
    boxes, visible = observe_boxes(approach.slice(0, 1), camera, B738)
    centres, _ = camera_poses(approach.slice(0, 1), camera)
    span_px = camera.camera_matrix[0, 0] * B738.span_m / np.linalg.norm(centres[0])
    assert visible[0] and span_px <= boxes[0, 2] <= 1.05 * span_px
    assert 0.2 < boxes[0, 3] / boxes[0, 2] < 0.6


def test_visibility_rules(registry, wsss, approach):
    descriptor = registry.camera("wsss-cam1")
    t = sample(approach, 50)
    backwards = descriptor.model_copy(update={"orientation": descriptor.orientation.model_copy(update={"azimuth_deg": 27.3})})
    boxes, visible = observe_boxes(t, CameraModel.from_descriptor(backwards, wsss), B738)
    assert not visible.any() and np.isnan(boxes).all()  # behind the camera: no box at all
    aside = descriptor.model_copy(update={"orientation": descriptor.orientation.model_copy(update={"azimuth_deg": 297.3})})
    boxes, visible = observe_boxes(t, CameraModel.from_descriptor(aside, wsss), B738)
    camera = CameraModel.from_descriptor(aside, wsss)
    outside = np.isfinite(boxes[:, 0]) & ~camera.in_image(boxes[:, 0], boxes[:, 1])
    assert outside.any() and not visible[outside].any()  # in front of the camera but outside the image
    wide = descriptor.model_copy(update={"intrinsics": descriptor.intrinsics.model_copy(update={"fx_px": 500.0, "fy_px": 500.0})})
    boxes, visible = observe_boxes(t, CameraModel.from_descriptor(wide, wsss), B738)
    assert (boxes[:, 2] < 3.0).any() and not visible[boxes[:, 2] < 3.0].any() and visible[boxes[:, 2] >= 3.0].all()


def test_empty_trajectory(registry, wsss, approach):
    boxes, visible = observe_boxes(approach.slice(0, 0), CameraModel.from_descriptor(registry.camera("wsss-cam1"), wsss), B738)
    assert boxes.shape == (0, 4) and visible.shape == (0,)


coefficient = st.floats(-0.3, 0.3, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(coefficient, coefficient, st.floats(-0.01, 0.01), st.floats(-0.01, 0.01), coefficient)
def test_numpy_lens_model_matches_opencv(k1, k2, p1, p2, k3):
    from towerkit.descriptors import Registry

    registry = Registry.default()
    descriptor = registry.camera("egll-cam1").model_copy(update={"distortion": (k1, k2, p1, p2, k3)})
    camera = CameraModel.from_descriptor(descriptor, registry.airport("EGLL"))
    rng = np.random.default_rng(0)
    enu = rng.normal(size=(200, 3)) * [300.0, 300.0, 40.0] + camera.rotation[2] * 2000.0
    u, v, _ = camera.enu_to_pixel(enu[:, 0], enu[:, 1], enu[:, 2])
    lu, lv = lens_pixels(enu @ camera.rotation.T, camera)
    np.testing.assert_allclose(lu, u, atol=1e-6)
    np.testing.assert_allclose(lv, v, atol=1e-6)
