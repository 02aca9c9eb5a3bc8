"""A cheap analytic sky, horizon and ground for rendered tower-camera frames, driven by the sun's elevation.

Radiance is linear RGB in arbitrary units where the clear noon sky at the horizon is about 1. The model is
hand-tuned keyframes rather than a full scattering solution, but each effect has its physical cause:

- sky: zenith and horizon colours keyed by sun elevation (deep blue at noon, warm and dim towards the sun at dawn
  and dusk, dark blue in twilight), a gradient with each pixel's ray elevation, a haze band just above the horizon
  and a forward-scattering aureole around the sun;
- horizon: where rays dip by acos(R / (R + h)) below the camera's horizontal (the sea horizon of a camera h metres
  up; ~0.16 deg for a 25 m mast), anti-aliased over one pixel;
- ground: dark, with procedural texture laid out in ground coordinates (so it foreshortens correctly), faded out
  where a pixel's footprint exceeds the texture scale (no aliasing), and aerial perspective (Koschmieder's law:
  transmittance exp(-3.912 d / visibility), the path filled with horizon-coloured airlight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

EARTH_RADIUS_M = 6_371_000.0
KOSCHMIEDER = 3.912  # -ln(0.02): the contrast threshold that defines meteorological visibility

# Sun elevation (deg) -> zenith, horizon towards the sun, horizon away from the sun (linear RGB).
_SKY_KEYS_DEG = np.array([-18.0, -12.0, -6.0, -2.0, 0.0, 5.0, 11.0, 25.0, 45.0, 90.0])
_ZENITH = np.array([
    [0.0004, 0.0005, 0.0010], [0.0012, 0.0018, 0.0045], [0.006, 0.010, 0.025], [0.018, 0.032, 0.080],
    [0.030, 0.055, 0.140], [0.055, 0.115, 0.300], [0.075, 0.165, 0.430], [0.090, 0.220, 0.600],
    [0.100, 0.250, 0.690], [0.105, 0.265, 0.730],
])
_HORIZON_SUN = np.array([
    [0.0006, 0.0006, 0.0010], [0.0040, 0.0032, 0.0040], [0.060, 0.030, 0.018], [0.220, 0.110, 0.050],
    [0.400, 0.220, 0.100], [0.620, 0.450, 0.280], [0.750, 0.620, 0.450], [0.900, 0.860, 0.800],
    [0.930, 0.960, 1.000], [0.950, 0.990, 1.050],
])
_HORIZON_ANTI = np.array([
    [0.0005, 0.0005, 0.0009], [0.0015, 0.0017, 0.0030], [0.010, 0.011, 0.018], [0.040, 0.045, 0.065],
    [0.080, 0.090, 0.120], [0.200, 0.220, 0.260], [0.340, 0.380, 0.440], [0.560, 0.650, 0.780],
    [0.700, 0.800, 0.960], [0.740, 0.840, 1.020],
])
# Vertical optical depth per channel (Rayleigh + a clear tropical aerosol load) for the colour of direct sunlight.
_OPTICAL_DEPTH_RGB = np.array([0.10, 0.16, 0.30])
# Radiance of a white Lambertian plate facing the overhead sun, relative to the noon horizon sky (~5x: direct
# irradiance is about ten times the diffuse irradiance on a clear day).
_SUN_STRENGTH = 5.0


def _interp_rgb(keys: np.ndarray, table: np.ndarray, x: float) -> np.ndarray:
    return np.array([np.interp(x, keys, table[:, c]) for c in range(3)])


def air_mass(elevation_deg: float) -> float:
    """Kasten-Young relative air mass (1 at the zenith, ~38 at the horizon); capped below the horizon."""
    e = max(elevation_deg, -0.5)
    return 1.0 / (math.sin(math.radians(e)) + 0.50572 * (e + 6.07995) ** -1.6364) if e > -0.5 else 40.0


def transmittance(distance_m: np.ndarray | float, visibility_m: float) -> np.ndarray:
    """Koschmieder: fraction of an object's contrast left after `distance_m` of air with meteorological visibility."""
    return np.exp(-KOSCHMIEDER * np.asarray(distance_m, dtype=np.float64) / visibility_m)


def horizon_dip_rad(height_m: float, radius_m: float = EARTH_RADIUS_M) -> float:
    """How far below the camera's horizontal the sea horizon lies for a camera `height_m` above the surface."""
    return math.acos(radius_m / (radius_m + max(height_m, 0.0)))


def ground_distance_m(depression_rad: np.ndarray, height_m: float, radius_m: float = EARTH_RADIUS_M) -> np.ndarray:
    """Slant range along rays `depression_rad` below the horizontal to a spherical surface `height_m` below (NaN:
    the ray misses the Earth, i.e. it is above the horizon)."""
    h = max(height_m, 0.01)
    s = np.sin(np.asarray(depression_rad, dtype=np.float64))
    disc = ((radius_m + h) * s) ** 2 - (2.0 * radius_m * h + h * h)
    with np.errstate(invalid="ignore"):
        t = (radius_m + h) * s - np.sqrt(disc)
    return np.where((disc >= 0.0) & (s > 0.0), t, np.nan)


@dataclass(frozen=True)
class Lighting:
    """Everything the renderer needs to know about the light at one time of day (linear RGB)."""

    sun_elevation_deg: float
    sun_azimuth_deg: float
    sun_direction_enu: np.ndarray
    sun_rgb: np.ndarray  # radiance of a white Lambertian plate facing the sun
    zenith_rgb: np.ndarray
    horizon_sun_rgb: np.ndarray
    horizon_anti_rgb: np.ndarray
    gradient_scale_deg: float

    @property
    def sky_ambient_rgb(self) -> np.ndarray:
        """Radiance of a white plate facing up into the diffuse sky (the sky's mean radiance)."""
        return 0.45 * self.zenith_rgb + 0.3 * (self.horizon_sun_rgb + self.horizon_anti_rgb)

    def ground_irradiance_rgb(self) -> np.ndarray:
        """Radiance of a white horizontal plate on the ground (sun plus sky)."""
        return self.sun_rgb * max(math.sin(math.radians(self.sun_elevation_deg)), 0.0) + self.sky_ambient_rgb


def lighting_for(sun_elevation_deg: float, sun_azimuth_deg: float) -> Lighting:
    """The light of a clear day with the sun at this elevation and azimuth."""
    s = float(sun_elevation_deg)
    sun_dir = np.array([
        math.sin(math.radians(sun_azimuth_deg)) * math.cos(math.radians(s)),
        math.cos(math.radians(sun_azimuth_deg)) * math.cos(math.radians(s)),
        math.sin(math.radians(s)),
    ])
    above = float(np.clip((s + 1.0) / 3.0, 0.0, 1.0))  # the disc sets over ~ -1..2 deg (disc, refraction, haze)
    colour = np.exp(-_OPTICAL_DEPTH_RGB * air_mass(s)) / np.exp(-_OPTICAL_DEPTH_RGB)  # white at the zenith
    return Lighting(
        sun_elevation_deg=s,
        sun_azimuth_deg=float(sun_azimuth_deg) % 360.0,
        sun_direction_enu=sun_dir,
        sun_rgb=_SUN_STRENGTH * above * colour,
        zenith_rgb=_interp_rgb(_SKY_KEYS_DEG, _ZENITH, s),
        horizon_sun_rgb=_interp_rgb(_SKY_KEYS_DEG, _HORIZON_SUN, s),
        horizon_anti_rgb=_interp_rgb(_SKY_KEYS_DEG, _HORIZON_ANTI, s),
        gradient_scale_deg=float(np.interp(s, [-12.0, 0.0, 20.0], [4.0, 5.0, 8.0])),
    )


def horizon_rgb(lighting: Lighting, azimuth_rad: np.ndarray) -> np.ndarray:
    """Sky radiance (..., 3) right at the horizon in the directions `azimuth_rad`: warmer towards the sun."""
    azimuth = np.asarray(azimuth_rad)
    towards = 0.5 * (1.0 + np.cos(azimuth - np.asarray(math.radians(lighting.sun_azimuth_deg), azimuth.dtype)))
    weight = (towards**2)[..., None]
    anti, sun = (np.asarray(c, azimuth.dtype) for c in (lighting.horizon_anti_rgb, lighting.horizon_sun_rgb))
    return anti + weight * (sun - anti)


def sky_rgb(lighting: Lighting, elevation_rad: np.ndarray, azimuth_rad: np.ndarray, rays_enu: np.ndarray) -> np.ndarray:
    """Sky radiance (..., 3) along rays with these elevations/azimuths (rays_enu (..., 3) for the sun angle)."""
    dtype = np.asarray(elevation_rad).dtype
    elev_deg = np.degrees(np.maximum(elevation_rad, 0.0))[..., None]
    horizon = horizon_rgb(lighting, azimuth_rad)
    blend = 1.0 - np.exp(-elev_deg / np.asarray(lighting.gradient_scale_deg, dtype))
    sky = horizon + blend * (np.asarray(lighting.zenith_rgb, dtype) - horizon)
    sky += np.asarray(0.12, dtype) * horizon * np.exp(-elev_deg / np.asarray(1.2, dtype))  # haze hugging the horizon
    cos_gamma = np.clip(rays_enu @ np.asarray(lighting.sun_direction_enu, dtype), -1.0, 1.0)
    gamma = np.arccos(cos_gamma)[..., None]
    aureole = np.asarray(0.02, dtype) * np.exp(-gamma / np.asarray(0.5, dtype))
    aureole += np.asarray(0.2, dtype) * np.exp(-gamma / np.asarray(0.05, dtype))
    return sky + aureole * np.asarray(lighting.sun_rgb, dtype)


def value_noise(coords_x: np.ndarray, coords_y: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Bilinear value noise: `grid` (n, n) sampled (wrapping) at grid coordinates x, y (float arrays)."""
    import cv2

    n = grid.shape[0]
    map_x = np.mod(coords_x, n).astype(np.float32)
    map_y = np.mod(coords_y, n).astype(np.float32)
    return cv2.remap(grid.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


@dataclass(frozen=True)
class GroundStyle:
    """Look of the ground: base albedo, texture octaves (scale in metres, amplitude)."""

    albedo_rgb: tuple[float, float, float] = (0.034, 0.041, 0.032)
    octaves: tuple[tuple[float, float], ...] = ((900.0, 0.35), (220.0, 0.30), (55.0, 0.25), (14.0, 0.2))


def ground_texture(
    east_m: np.ndarray, north_m: np.ndarray, footprint_m: np.ndarray, style: GroundStyle, rng: np.random.Generator
) -> np.ndarray:
    """Multiplicative albedo texture (~1 on average) at ground points; octaves finer than the pixel footprint fade
    out, so far ground turns smooth instead of aliasing into noise."""
    texture = np.ones(east_m.shape, dtype=np.float32)
    for scale_m, amplitude in style.octaves:
        grid = rng.uniform(-1.0, 1.0, size=(256, 256))
        rotation = rng.uniform(0.0, 2.0 * math.pi)
        c, s = math.cos(rotation), math.sin(rotation)
        x = (c * east_m - s * north_m) / scale_m
        y = (s * east_m + c * north_m) / scale_m
        fade = np.exp(-2.0 * (footprint_m / scale_m) ** 2)
        texture += (amplitude * fade * value_noise(x, y, grid)).astype(np.float32)
    return np.clip(texture, 0.2, None)


def background_rgb(
    rays_enu: np.ndarray,
    lighting: Lighting,
    camera_height_m: float,
    visibility_m: float,
    rng: np.random.Generator,
    style: GroundStyle = GroundStyle(),
) -> np.ndarray:
    """Linear radiance (H, W, 3) float32 of sky, horizon and ground seen along per-pixel unit rays (H, W, 3) ENU.

    Sky colours are computed in float32; the horizon and ground geometry in float64 (sub-milliradian angles)."""
    rays = np.asarray(rays_enu, dtype=np.float64)
    elevation = np.arcsin(np.clip(rays[..., 2], -1.0, 1.0))
    azimuth = np.arctan2(rays[..., 0], rays[..., 1])
    sky = sky_rgb(lighting, elevation.astype(np.float32), azimuth.astype(np.float32), rays.astype(np.float32))

    dip = horizon_dip_rad(camera_height_m)
    # Signed distance to the horizon in pixels (positive = sky), from the local rate of elevation per pixel row.
    per_row = np.abs(np.gradient(elevation, axis=0)) + np.abs(np.gradient(elevation, axis=1)) + 1e-12
    sky_cover = np.clip(0.5 + (elevation + dip) / per_row, 0.0, 1.0).astype(np.float32)[..., None]

    depression = np.maximum(-elevation, dip + 1e-9)
    distance = ground_distance_m(depression, camera_height_m)
    horizon_range = math.sqrt(2.0 * EARTH_RADIUS_M * max(camera_height_m, 0.01))
    distance = np.nan_to_num(distance, nan=horizon_range)
    distance = np.minimum(distance, horizon_range)
    ground_along = distance * np.cos(depression)
    footprint = np.abs(np.gradient(ground_along, axis=0)) + np.abs(np.gradient(ground_along, axis=1))
    footprint = np.maximum(footprint, distance / 1000.0)
    texture = ground_texture(ground_along * np.sin(azimuth), ground_along * np.cos(azimuth), footprint, style, rng)
    albedo = np.asarray(style.albedo_rgb, np.float32)[None, None, :] * texture[..., None]
    ground = albedo * np.asarray(lighting.ground_irradiance_rgb(), np.float32)
    t = transmittance(distance, visibility_m).astype(np.float32)[..., None]
    ground = t * ground + (1.0 - t) * horizon_rgb(lighting, azimuth.astype(np.float32))

    out = sky_cover * sky + (1.0 - sky_cover) * ground
    return out.astype(np.float32)
