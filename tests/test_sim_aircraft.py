"""Aircraft types (OpenAP data), their meshes and key points, and the attitude rotations."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.errors import DataError
from towerkit.geo import enu_to_enu_rotation
from towerkit.sim.flight.aircraft import KNOTS_PER_MPS, PART_NAMES, aircraft_type, body_to_enu_rotation, known_aircraft_codes
from towerkit.camera.attitude import enu_to_enu_rotations

CODES = known_aircraft_codes()


def test_required_types_are_known():
    assert {"B738", "A320", "B77W", "A359"} <= set(CODES)
    assert any(aircraft_type(c).n_engines == 4 for c in CODES)


@pytest.mark.parametrize("code", ["B738", "A320", "B77W", "A359"])
def test_dimensions_and_speed_come_from_openap(code):
    from openap import WRAP, prop

    data = prop.aircraft(code)
    a = aircraft_type(code.lower())
    assert a.code == code
    assert a.span_m == data["wing"]["span"] and a.length_m == data["fuselage"]["length"]
    assert a.fuselage_width_m == data["fuselage"]["width"] and a.wing_sweep_deg == data["wing"]["sweep"]
    assert a.n_engines == data["engine"]["number"]
    assert a.approach_speed_kt == pytest.approx(WRAP(code).finalapp_vcas()["default"] * KNOTS_PER_MPS)
    assert 120.0 < a.approach_speed_kt < 170.0
    assert a.height_m > a.fuselage_height_m + a.belly_clearance_m


def test_unknown_type_lists_the_known_ones():
    with pytest.raises(DataError, match="unknown aircraft type 'C172'.*B738"):
        aircraft_type("C172")


@pytest.mark.parametrize("code", CODES)
def test_mesh_is_scaled_to_the_real_dimensions(code):
    a = aircraft_type(code)
    vertices, faces = a.mesh()
    assert vertices.dtype == np.float64 and faces.dtype == np.int32 and faces.min() >= 0 and faces.max() < len(vertices)
    extent = vertices.max(axis=0) - vertices.min(axis=0)
    np.testing.assert_allclose(extent, [a.length_m, a.span_m, a.height_m], rtol=1e-9)
    assert not vertices.flags.writeable and not faces.flags.writeable
    assert abs(vertices[:, 0].mean()) < 0.15 * a.length_m  # origin near the middle, not at the nose


@pytest.mark.parametrize("code", ["B738", "A388"])
def test_every_part_is_closed_and_outward(code):
    a = aircraft_type(code)
    vertices, faces = a.mesh()
    parts = a.mesh_face_parts()
    assert parts.shape == (len(faces),) and set(parts.tolist()) == set(range(len(PART_NAMES)))
    edges = Counter()
    for f in faces.tolist():
        for i in range(3):
            edges[(f[i], f[(i + 1) % 3])] += 1
    assert all(count == 1 for count in edges.values()), "an edge is used twice in one direction"
    assert all((b, a_) in edges for a_, b in edges), "an edge lacks its opposite (the surface is open)"
    a0, b0, c0 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    volume = np.einsum("ij,ij->i", a0, np.cross(b0, c0)) / 6.0
    for code_ in range(len(PART_NAMES)):
        assert volume[parts == code_].sum() > 0.0, PART_NAMES[code_]
    areas = np.linalg.norm(np.cross(b0 - a0, c0 - a0), axis=1)
    assert areas.min() > 1e-8, "degenerate triangle"


def test_key_points_are_named_mesh_vertices_where_they_should_be():
    a = aircraft_type("B744")
    vertices, _ = a.mesh()
    keys = a.key_points_body()
    expected = {"nose", "tail_cone", "left_wing_tip", "right_wing_tip", "fin_top", "fuselage_top", "fuselage_bottom"}
    assert expected | {f"engine_{i}" for i in range(1, 5)} == set(keys)
    for name, point in keys.items():
        assert np.min(np.linalg.norm(vertices - point, axis=1)) < 1e-12, name
    assert keys["nose"][0] == vertices[:, 0].max()
    assert keys["fin_top"][2] == vertices[:, 2].min()
    assert keys["right_wing_tip"][1] == pytest.approx(a.span_m / 2) and keys["left_wing_tip"][1] == pytest.approx(-a.span_m / 2)
    assert keys["fuselage_bottom"][2] - keys["fuselage_top"][2] == pytest.approx(a.fuselage_height_m)
    engine_y = [keys[f"engine_{i}"][1] for i in range(1, 5)]
    assert engine_y == sorted(engine_y) and engine_y[0] < 0 < engine_y[-1]


def test_box_points_are_the_hull_vertices():
    a = aircraft_type("B738")
    vertices, _ = a.mesh()
    points = a.box_points_body()
    assert 20 < len(points) < len(vertices)
    for point in points:
        assert np.min(np.linalg.norm(vertices - point, axis=1)) < 1e-12
    # Every extreme of every direction is reached by a hull point.
    rng = np.random.default_rng(3)
    for direction in rng.normal(size=(200, 3)):
        assert np.max(points @ direction) == pytest.approx(np.max(vertices @ direction), abs=1e-9)


angles = st.floats(-180.0, 360.0, allow_nan=False)
small = st.floats(-60.0, 60.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(angles, small, small)
def test_body_to_enu_is_a_rotation(track, pitch, bank):
    r = body_to_enu_rotation(track, pitch, bank)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    forward = r[:, 0]
    assert np.degrees(np.arcsin(forward[2])) == pytest.approx(pitch, abs=1e-9)  # pitch lifts the nose
    if abs(pitch) < 89:
        gap = (np.degrees(np.arctan2(forward[0], forward[1])) - track + 180.0) % 360.0 - 180.0
        assert gap == pytest.approx(0.0, abs=1e-7)


def test_attitude_signs_and_vectorised_form():
    east = body_to_enu_rotation(90.0, 0.0, 0.0)
    np.testing.assert_allclose(east[:, 0], [1, 0, 0], atol=1e-15)  # nose east
    np.testing.assert_allclose(east[:, 1], [0, -1, 0], atol=1e-15)  # right wing south
    np.testing.assert_allclose(east[:, 2], [0, 0, -1], atol=1e-15)  # body z down
    banked = body_to_enu_rotation(0.0, 0.0, 20.0)
    assert banked[2, 1] < 0  # positive bank: right wing down
    rng = np.random.default_rng(0)
    t, p, b = rng.uniform(0, 360, 50), rng.uniform(-10, 10, 50), rng.uniform(-30, 30, 50)
    stack = body_to_enu_rotation(t, p, b)
    assert stack.shape == (50, 3, 3)
    for i in range(50):
        np.testing.assert_allclose(stack[i], body_to_enu_rotation(t[i], p[i], b[i]), atol=1e-15)


def test_enu_to_enu_rotations_match_the_geo_function():
    rng = np.random.default_rng(1)
    lat, lon = rng.uniform(-80, 80, 20), rng.uniform(-180, 180, 20)
    target = (51.47, -0.45, 30.0)
    stack = enu_to_enu_rotations(lat, lon, target)
    for i in range(20):
        np.testing.assert_allclose(stack[i], enu_to_enu_rotation((lat[i], lon[i], 0.0), target), atol=1e-14)
