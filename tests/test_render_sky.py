"""Sky, horizon, ground and tone mapping: geometry of the horizon (dip, roll), ground ranges, Koschmieder
extinction, colours by sun elevation, exposure and the sRGB round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from towerkit.camera import CameraModel
from towerkit.descriptors import Camera
from towerkit.sim.rendering.frame import camera_rays_enu, prepare_background
from towerkit.sim.rendering.sky import (
    EARTH_RADIUS_M,
    background_rgb,
    ground_distance_m,
    horizon_dip_rad,
    horizon_rgb,
    lighting_for,
    transmittance,
)
from towerkit.sim.rendering.tone import SRGB8_TO_LINEAR, auto_exposure, encode_8bit, linear_to_srgb, noise_gain, shoulder, srgb_to_linear


def tiny_camera(wsss, roll_deg=0.0, elevation_deg=0.5, height_m=24.9, size=(240, 135), fx=600.0) -> CameraModel:
    camera = Camera.model_validate({
        "id": "sky-test", "airport": "WSSS", "runway": "02L",
        "position": {"lat_deg": 1.355, "lon_deg": 103.984, "height_m": height_m},
        "orientation": {"azimuth_deg": 207.3, "elevation_deg": elevation_deg, "roll_deg": roll_deg},
        "intrinsics": {"width_px": size[0], "height_px": size[1], "fx_px": fx, "fy_px": fx},
    })
    return CameraModel.from_descriptor(camera, wsss)


def test_horizon_dip_matches_the_small_angle_formula():
    for h in (10.0, 25.0, 100.0):
        assert horizon_dip_rad(h) == pytest.approx(math.sqrt(2.0 * h / EARTH_RADIUS_M), rel=1e-3)
    assert horizon_dip_rad(0.0) == 0.0


def test_ground_distance_lands_on_the_sphere_and_misses_above_the_horizon():
    h = 25.0
    dip = horizon_dip_rad(h)
    depressions = np.array([dip * 1.001, 0.01, 0.1, 1.0])
    t = ground_distance_m(depressions, h)
    # The point t along the ray from (0, 0, R + h) lies on the sphere of radius R.
    points = np.stack([t * np.cos(depressions), EARTH_RADIUS_M + h - t * np.sin(depressions)], axis=1)
    assert np.linalg.norm(points, axis=1) == pytest.approx(np.full(4, EARTH_RADIUS_M), abs=1e-3)
    assert t[-1] == pytest.approx(h / math.sin(1.0), rel=1e-4)  # steep rays: flat-earth limit
    assert t[0] == pytest.approx(math.sqrt(2 * EARTH_RADIUS_M * h), rel=0.05)  # grazing: distance to the horizon
    assert np.all(np.isnan(ground_distance_m(np.array([dip * 0.99, 0.0, -0.1]), h)))


def test_koschmieder_contrast_is_two_percent_at_the_visibility():
    assert float(transmittance(30_000.0, 30_000.0)) == pytest.approx(0.02, rel=1e-3)
    assert float(transmittance(0.0, 30_000.0)) == 1.0
    t = transmittance(np.array([1e3, 1e4, 2e4]), 50_000.0)
    assert np.all(np.diff(t) < 0)


def test_sky_colour_follows_the_sun():
    noon, dusk, night = lighting_for(70.0, 150.0), lighting_for(2.0, 250.0), lighting_for(-12.0, 250.0)
    assert noon.zenith_rgb[2] > noon.zenith_rgb[0] * 3  # deep blue
    assert np.sum(noon.horizon_anti_rgb) > 20 * np.sum(night.horizon_anti_rgb)  # twilight is dim
    toward = horizon_rgb(dusk, np.radians(250.0))
    away = horizon_rgb(dusk, np.radians(70.0))
    assert toward[0] / toward[2] > 1.5 > away[0] / away[2]  # warm towards the low sun only
    assert toward.sum() > away.sum()
    assert dusk.sun_rgb[0] > dusk.sun_rgb[2] * 1.5  # reddened sunlight
    assert np.all(night.sun_rgb == 0.0)  # no direct light below the horizon


def horizon_rows(image: np.ndarray) -> np.ndarray:
    """Per column, the row where brightness drops the most (sky above, dark ground below)."""
    luminance = image.astype(np.float64).mean(axis=2)
    return np.argmin(np.diff(luminance, axis=0), axis=0)


def expected_horizon_v(camera: CameraModel, column: float) -> float:
    """Row at which the ray `dip` below the horizontal crosses the column (searched along the column)."""
    dip = horizon_dip_rad(camera.camera.position.height_m)
    v = np.linspace(0, camera.image_size_px[1] - 1, 4000)
    rays = camera.pixel_to_ray_enu(np.full_like(v, column), v)
    elevation = np.arcsin(rays[:, 2])
    return float(np.interp(-dip, elevation[::-1], v[::-1]))


@pytest.mark.parametrize("roll_deg", [0.0, 8.0])
def test_horizon_sits_where_the_camera_model_puts_it(wsss, roll_deg):
    camera = tiny_camera(wsss, roll_deg=roll_deg)
    lighting = lighting_for(60.0, 150.0)
    radiance = background_rgb(camera_rays_enu(camera), lighting, 24.9, 60_000.0, np.random.default_rng(0))
    rows = horizon_rows(radiance)
    for column in (20, 120, 220):
        assert rows[column] + 0.5 == pytest.approx(expected_horizon_v(camera, column), abs=1.0)
    if roll_deg:
        slope = (rows[220] - rows[20]) / 200.0
        assert slope == pytest.approx(-math.tan(math.radians(roll_deg)), abs=0.02)  # clockwise roll: horizon tilts


def test_sky_brighter_and_bluer_than_ground_at_noon_and_ground_has_texture(wsss):
    camera = tiny_camera(wsss, elevation_deg=-1.0, fx=300.0)
    background = prepare_background(camera, lighting_for(70.0, 150.0), visibility_m=60_000.0, noise_sigma_levels=1.0)
    image = background.image_bgr.astype(np.float64)
    assert not background.image_bgr.flags.writeable
    top, bottom = image[:5].mean(axis=(0, 1)), image[-5:].mean(axis=(0, 1))
    assert top[0] > top[2] + 20  # BGR: sky blue
    assert top.mean() > bottom.mean() + 40  # dark ground
    def roughness(rows: np.ndarray) -> float:
        return float(np.abs(np.diff(rows[:, :, 1], axis=1)).mean())

    assert roughness(image[-40:]) > 4.0 * roughness(image[:40])  # texture on the ground, a smooth sky


def test_dawn_exposure_hits_the_gain_limit_and_raises_noise(wsss):
    camera = tiny_camera(wsss)
    dawn = prepare_background(camera, lighting_for(-11.8, 105.0), visibility_m=60_000.0, noise_sigma_levels=1.0)
    noon = prepare_background(camera, lighting_for(70.0, 145.0), visibility_m=60_000.0, noise_sigma_levels=1.0)
    assert dawn.exposure > 10 * noon.exposure
    assert dawn.noise_sigma_levels > 2 * noon.noise_sigma_levels
    assert dawn.image_bgr.mean() < noon.image_bgr.mean() - 60  # the gain runs out: twilight stays dim


def test_tone_mapping_round_trip_and_shoulder():
    codes = np.arange(256, dtype=np.uint8)
    assert np.array_equal(encode_8bit(SRGB8_TO_LINEAR[codes]), codes)  # compositing leaves untouched pixels exact
    x = np.linspace(0.0, 1.0, 101, dtype=np.float32)
    assert np.allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-6)
    y = shoulder(np.array([0.0, 0.3, 0.6, 1.0, 5.0, 100.0], dtype=np.float32))
    assert y[:3] == pytest.approx([0.0, 0.3, 0.6]) and np.all(np.diff(y) > 0) and y[-1] < 1.0
    assert auto_exposure(np.full((4, 4, 3), 0.5)) == pytest.approx(0.84)
    assert auto_exposure(np.full((4, 4, 3), 1e-6)) == 25.0
    assert noise_gain(0.3) == 1.0 and noise_gain(25.0) == 4.0
