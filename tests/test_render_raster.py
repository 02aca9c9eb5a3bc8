"""Mesh rasterisation: exact anti-aliased coverage, painter's order, Lambertian shading, lights, compositing."""

from __future__ import annotations

import numpy as np
import pytest

from towerkit.sim.rendering.frame import composite_sprite
from towerkit.sim.rendering.look import LANDING_BEAM_DEG, aircraft_look, light_flux_rgb
from towerkit.sim.rendering.raster import (
    Sprite,
    add_point_lights,
    face_normals,
    light_reach_px,
    rasterise_mesh,
    shade_faces,
    sprite_supersample,
)
from towerkit.sim.rendering.sky import lighting_for

SQUARE_FACES = np.array([[0, 1, 2], [0, 2, 3]])


@pytest.fixture(scope="module")
def b738():
    from towerkit.sim.flight.aircraft import aircraft_type

    return aircraft_type("B738")


def square(x0: float, y0: float, side: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([x0, x0 + side, x0 + side, x0]), np.array([y0, y0, y0 + side, y0 + side])


@pytest.mark.parametrize(("side", "tolerance"), [(5.0, 0.01), (1.5, 0.01), (0.6, 0.02), (0.15, 0.1)])
def test_coverage_equals_area_on_average_and_is_centred(side, tolerance):
    """Anti-aliased coverage: unbiased over sub-pixel positions, each within the supersampling quantum, and the
    coverage-weighted centre unbiased (one sample's centre may differ: box-filtered pixels lose sub-pixel detail)."""
    rng = np.random.default_rng(7)
    colour = np.array([[0.2, 0.4, 0.6], [0.2, 0.4, 0.6]])
    scale = 8  # tiny targets are drawn at 8x
    coverages, offsets = [], []
    for x0, y0 in rng.uniform(3.0, 9.0, size=(150, 2)):
        u, v = square(x0, y0, side)
        sprite = rasterise_mesh(u, v, np.full(4, 100.0), SQUARE_FACES, colour, (40, 20), supersample=4)
        total = float(sprite.alpha.sum())
        assert abs(total - side * side) <= 2.0 * side / scale + 1.0 / scale**2 + 1e-6
        assert sprite.premult.sum(axis=(0, 1)) == pytest.approx(total * colour[0], rel=1e-5)
        coverages.append(total)
        if total > 0:
            ys, xs = np.mgrid[0 : sprite.shape[0], 0 : sprite.shape[1]]
            centre = ((sprite.alpha * (xs + sprite.x0)).sum() / total, (sprite.alpha * (ys + sprite.y0)).sum() / total)
            offsets.append(np.subtract(centre, (x0 + side / 2, y0 + side / 2)))
    assert np.mean(coverages) == pytest.approx(side * side, rel=tolerance)
    offsets = np.array(offsets)
    standard_error = offsets.std(axis=0) / np.sqrt(len(offsets))
    assert np.all(np.abs(offsets.mean(axis=0)) < 0.01 + 3.0 * standard_error) and np.abs(offsets).max() < 0.5


def test_painter_draws_the_nearer_face_on_top_whatever_the_input_order():
    u = np.array([2.0, 12.0, 12.0, 2.0, 6.0, 16.0, 16.0, 6.0])
    v = np.array([2.0, 2.0, 12.0, 12.0, 4.0, 4.0, 14.0, 14.0])
    depth = np.array([50.0] * 4 + [10.0] * 4)  # the second square is nearer
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    red, blue = [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]
    colours = np.array([red, red, blue, blue])
    for order in ([0, 1, 2, 3], [2, 3, 0, 1]):
        sprite = rasterise_mesh(u, v, depth, faces[order], colours[order], (30, 30), supersample=4)
        overlap = sprite.premult[9 - sprite.y0, 9 - sprite.x0]
        assert overlap == pytest.approx(blue, abs=1e-6)


def test_faces_behind_the_camera_or_outside_the_image_are_not_drawn():
    u, v = square(5.0, 5.0, 4.0)
    colours = np.ones((2, 3))
    assert rasterise_mesh(u, v, np.full(4, -5.0), SQUARE_FACES, colours, (40, 40)) is None
    assert rasterise_mesh(u + 100.0, v, np.full(4, 50.0), SQUARE_FACES, colours, (40, 40)) is None
    partly = rasterise_mesh(u - 7.0, v, np.full(4, 50.0), SQUARE_FACES, colours, (40, 40))
    assert partly.x0 == 0 and partly.alpha.sum() == pytest.approx(4.0 * 2.5, rel=0.05)  # cut at x = -0.5


def test_supersampling_grows_for_tiny_targets_and_shrinks_for_huge_ones():
    assert sprite_supersample(9.0, 3.0, 4) == 8
    assert sprite_supersample(100.0, 40.0, 4) == 4
    assert sprite_supersample(3000.0, 1500.0, 4) == 1


def test_lambert_shading_follows_the_sun_and_is_two_sided():
    # A vertical plate 100 m north of the camera (at the ENU origin), facing it.
    vertices = np.array([[-5.0, 100.0, 0.0], [5.0, 100.0, 0.0], [0.0, 100.0, 10.0]])
    faces = np.array([[0, 1, 2]])
    assert abs(face_normals(vertices, faces)[0] @ np.array([0.0, 1.0, 0.0])) == pytest.approx(1.0)
    albedo = np.full((1, 3), 0.8)
    sun_behind_camera = lighting_for(30.0, 180.0)  # from the south: lights the side the camera sees
    sun_behind_plate = lighting_for(30.0, 0.0)  # from the north: the camera sees the shaded side
    lit = shade_faces(vertices, faces, albedo, sun_behind_camera)[0]
    shaded = shade_faces(vertices, faces, albedo, sun_behind_plate)[0]
    assert lit - shaded == pytest.approx(0.8 * sun_behind_camera.sun_rgb * np.cos(np.radians(30.0)), rel=1e-9)
    assert np.all(shaded > 0.0)  # sky and ground light still reach the shaded side
    # Winding does not matter: normals are turned towards the camera.
    assert shade_faces(vertices, faces[:, ::-1], albedo, sun_behind_camera)[0] == pytest.approx(lit)


def test_landing_lights_shine_forward_and_fall_off_with_range(b738):
    look = aircraft_look(b738)
    forward = np.array([0.0, -1.0, 0.0])  # flying south, towards a camera at the origin
    near = look.light_positions + np.array([0.0, 2000.0, 100.0])
    far = look.light_positions + np.array([0.0, 4000.0, 200.0])
    flux_near = light_flux_rgb(look, forward, near, 1.0, 5000.0)
    flux_far = light_flux_rgb(look, forward, far, 1.0, 5000.0)
    landing = np.nonzero(look.light_beam)[0]
    assert flux_near[landing, 0] / flux_far[landing, 0] == pytest.approx(4.0, rel=0.02)
    away = light_flux_rgb(look, -forward, near, 1.0, 5000.0)
    assert np.all(away[landing] < 1e-6 * flux_near[landing])
    off_axis = light_flux_rgb(look, np.array([np.sin(np.radians(LANDING_BEAM_DEG)), -np.cos(np.radians(LANDING_BEAM_DEG)), 0.0]), near, 1.0, 5000.0)
    assert off_axis[landing, 0] / flux_near[landing, 0] == pytest.approx(np.exp(-1.0), rel=0.1)
    nav = np.nonzero(~look.light_beam)[0]
    assert away[nav] == pytest.approx(flux_near[nav], rel=1e-3)  # navigation lights shine all round
    assert flux_near[nav, 0].max() > flux_near[nav, 1].min()  # one red, one green


def test_point_light_flux_is_conserved_and_does_not_mutate_the_sprite():
    sprite = Sprite(0, 0, np.zeros((30, 30, 3), np.float32), np.zeros((30, 30), np.float32))
    lit = add_point_lights(sprite, np.array([15.2]), np.array([14.7]), np.array([[2.0, 1.0, 0.5]]))
    assert sprite.emission is None
    assert lit.emission.sum(axis=(0, 1)) == pytest.approx([2.0, 1.0, 0.5], rel=0.01)


def test_composite_blends_in_linear_light_and_keeps_untouched_pixels():
    frame = np.full((10, 10, 3), 200, np.uint8)
    premult = np.zeros((4, 4, 3), np.float32)
    alpha = np.zeros((4, 4), np.float32)
    premult[1, 1], alpha[1, 1] = 0.0, 1.0  # a black, fully covered pixel
    premult[2, 2], alpha[2, 2] = 0.0, 0.5  # half covered
    composite_sprite(frame, Sprite(3, 3, premult, alpha), exposure=1.0, transmittance_=1.0)
    assert frame[4, 4].tolist() == [0, 0, 0]
    half = frame[5, 5, 0]
    sky_linear = ((200 / 255 + 0.055) / 1.055) ** 2.4
    assert half == round(255 * (1.055 * (0.5 * sky_linear) ** (1 / 2.4) - 0.055))  # half the light, not half the code
    untouched = np.ones((10, 10), bool)
    untouched[4, 4] = untouched[5, 5] = False
    assert np.all(frame[untouched] == 200)
    hazy = np.full((10, 10, 3), 200, np.uint8)
    composite_sprite(hazy, Sprite(3, 3, premult, alpha), exposure=1.0, transmittance_=0.25)
    assert 0 < hazy[4, 4, 0] < 200 and hazy[4, 4, 0] > frame[5, 5, 0]  # extinction fades it towards the sky


def test_light_reach_covers_the_glow_and_drops_faint_lights():
    assert light_reach_px(1e-6, 1.0) == 0.0
    assert light_reach_px(0.05, 25.0) > light_reach_px(0.05, 1.0) > 0.0  # twilight gain shows more of the glow
    flux, exposure = 40.0, 25.0
    reach = light_reach_px(flux, exposure)
    sprite = Sprite(0, 0, np.zeros((101, 101, 3), np.float32), np.zeros((101, 101), np.float32))
    lit = add_point_lights(sprite, np.array([50.0]), np.array([50.0]), np.array([[flux, flux, flux]]))
    ys, xs = np.mgrid[0:101, 0:101]
    outside = np.hypot(xs - 50.0, ys - 50.0) > reach
    inside = np.hypot(xs - 50.0, ys - 50.0) < reach - 2.0
    assert lit.emission[outside, 0].max() * exposure < 1.6e-4  # nothing visible is cut off at the region's edge
    assert lit.emission[inside, 0].min() * exposure > 1.5e-4
