"""One camera's frames at one time of day: a precomputed background, then per frame the aircraft and sensor noise.

Everything static is done once per clip (`CameraBackground`: rays through the camera model, sky, horizon, ground,
exposure; `NoiseBank`: sensor noise fields). A frame is then the background plus noise (two saturating OpenCV ops), and
the aircraft composited into a small region, which keeps 1920x1080 rendering well above 40 frames/s.

The aircraft follows the same geometric chain as `towerkit.sim.observation.observe`: mesh vertices rotated from body axes to ENU
at the aircraft, then to ENU at the camera (exact, through ECEF), placed at the aircraft's position converted by
pyproj, and projected with the camera model. Compositing is in display-linear light: the sky behind the aircraft is
also the airlight in front of it, so with transmittance T the aircraft's opacity is coverage x T (Koschmieder).
Frames are BGR uint8 (OpenCV's channel order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from towerkit.camera import CameraModel
from towerkit.sim.rendering.look import AircraftLook, light_flux_rgb
from towerkit.sim.rendering.raster import Sprite, add_point_lights, light_reach_px, rasterise_mesh, shade_faces
from towerkit.sim.rendering.sky import GroundStyle, Lighting, background_rgb, transmittance
from towerkit.sim.rendering.tone import (
    SRGB8_TO_LINEAR,
    auto_exposure,
    encode_8bit,
    linear_to_srgb,
    noise_gain,
    radiance_to_display,
    shoulder,
)


@dataclass(frozen=True)
class CameraBackground:
    """The static part of one camera's frames at one time of day: BGR uint8 image (read-only), the exposure the
    camera settled on, the sensor noise level (8-bit levels) and the light."""

    camera_id: str
    image_bgr: np.ndarray
    exposure: float
    noise_sigma_levels: float
    lighting: Lighting


def camera_rays_enu(camera: CameraModel, step_px: int = 4) -> np.ndarray:
    """Unit viewing ray (H, W, 3) in ENU of every pixel centre, through the camera model (roll and distortion).

    `pixel_to_ray_enu` runs on a grid every `step_px` pixels (and the last row and column); rays in between are
    interpolated bilinearly and renormalised (a ray's direction is smooth in the pixel: at 4 px and fx = 4000 px the
    error is ~1e-6 rad, a thousandth of a pixel).
    """
    import cv2

    width, height = camera.image_size_px
    us = np.unique(np.append(np.arange(0, width, step_px), width - 1)).astype(np.float64)
    vs = np.unique(np.append(np.arange(0, height, step_px), height - 1)).astype(np.float64)
    grid_u, grid_v = np.meshgrid(us, vs)
    coarse = camera.pixel_to_ray_enu(grid_u, grid_v).reshape(len(vs), len(us), 3).astype(np.float32)
    # Fractional coarse-grid coordinates of every pixel (piecewise linear: the last cell may be narrower).
    map_x = np.interp(np.arange(width), us, np.arange(len(us))).astype(np.float32)
    map_y = np.interp(np.arange(height), vs, np.arange(len(vs))).astype(np.float32)
    map_x, map_y = np.meshgrid(map_x, map_y)
    rays = cv2.remap(coarse, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    rays /= np.linalg.norm(rays, axis=2, keepdims=True)
    return rays


def prepare_background(
    camera: CameraModel,
    lighting: Lighting,
    *,
    visibility_m: float,
    noise_sigma_levels: float,
    seed: int = 0,
    ground: GroundStyle = GroundStyle(),
) -> CameraBackground:
    """Render sky, horizon and ground for one camera and pick its exposure (once per camera and time of day).

    The camera's height above the sea (its MSL height) sets the horizon dip and the ground distances.
    """
    rays = camera_rays_enu(camera)
    radiance = background_rgb(
        rays, lighting, camera.camera.position.height_m, visibility_m, np.random.default_rng(seed), ground
    )
    exposure = auto_exposure(radiance)
    image = np.ascontiguousarray(encode_8bit(radiance_to_display(radiance, exposure))[..., ::-1])
    image.setflags(write=False)
    sigma = noise_sigma_levels * noise_gain(exposure)
    return CameraBackground(camera.id, image, exposure, sigma, lighting)


class NoiseBank:
    """Precomputed Gaussian sensor noise; each frame takes a random contiguous window of one of a few fields.

    Stored as positive and negative uint8 parts: noisy = saturate(saturate(clean + positive) - negative) is two
    OpenCV passes, the first of which allocates the new frame (3x faster than one mixed int16 add).
    """

    def __init__(self, shape: tuple[int, int, int], sigma_levels: float, rng: np.random.Generator, fields: int = 3) -> None:
        self.shape = shape
        self.size = int(np.prod(shape))
        self.extra = 4099 * shape[2]  # a window can start anywhere in the first `extra` values
        self.sigma_levels = float(sigma_levels)
        self._fields: list[tuple[np.ndarray, np.ndarray]] = []
        if self.sigma_levels <= 0.0:
            return
        for _ in range(fields):
            values = rng.standard_normal(self.size + self.extra, dtype=np.float32) * np.float32(self.sigma_levels)
            values = np.clip(np.rint(values), -255, 255).astype(np.int16)
            self._fields.append((np.maximum(values, 0).astype(np.uint8), np.maximum(-values, 0).astype(np.uint8)))

    def draw(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray] | None:
        """One frame's noise as (positive, negative) uint8 views of `shape`, or None when the level is zero."""
        if not self._fields:
            return None
        positive, negative = self._fields[int(rng.integers(len(self._fields)))]
        start = int(rng.integers(self.extra))
        window = slice(start, start + self.size)
        return positive[window].reshape(self.shape), negative[window].reshape(self.shape)

    @staticmethod
    def add(clean: np.ndarray, noise: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """A new uint8 array: clean + noise, saturated (the inputs are not modified)."""
        if noise is None:
            return clean.copy()
        import cv2

        noisy = cv2.add(clean, noise[0])
        cv2.subtract(noisy, noise[1], dst=noisy)
        return noisy


def composite_sprite(image_bgr: np.ndarray, sprite: Sprite, exposure: float, transmittance_: float) -> None:
    """Blend a scene-linear RGB sprite into a BGR uint8 frame region in place (display-linear light).

    out = sky (1 - a T) + a T shoulder(colour x exposure) + lights, with a the pixel coverage and T the
    transmittance: the sky behind the aircraft stands in for the airlight in front of it.
    """
    h, w = sprite.shape
    region = image_bgr[sprite.y0 : sprite.y0 + h, sprite.x0 : sprite.x0 + w]
    sky = SRGB8_TO_LINEAR[region]
    coverage = sprite.alpha[..., None]
    colour = np.divide(sprite.premult, coverage, out=np.zeros_like(sprite.premult), where=coverage > 1e-6)
    display = shoulder(colour[..., ::-1] * np.float32(exposure))
    opacity = coverage * np.float32(transmittance_)
    out = sky * (1.0 - opacity) + opacity * display
    if sprite.emission is not None:
        out = out + sprite.emission[..., ::-1] * np.float32(exposure)
    region[...] = np.round(linear_to_srgb(out) * 255.0).astype(np.uint8)


@dataclass(frozen=True)
class Pose:
    """An aircraft's placement relative to one camera: body-axes centre in camera ENU (m), body -> camera-ENU
    rotation (3, 3)."""

    centre_enu: np.ndarray
    rotation: np.ndarray


class FrameRenderer:
    """Frames of one camera at one time of day (background, noise bank and aircraft look are fixed)."""

    def __init__(
        self,
        camera: CameraModel,
        look: AircraftLook,
        background: CameraBackground,
        *,
        visibility_m: float,
        supersample: int = 4,
        lights: bool = True,
        noise_rng: np.random.Generator | None = None,
    ) -> None:
        self.camera = camera
        self.look = look
        self.background = background
        self.visibility_m = float(visibility_m)
        self.supersample = int(supersample)
        self.lights = bool(lights)
        width, height = camera.image_size_px
        self.noise = NoiseBank((height, width, 3), background.noise_sigma_levels, noise_rng or np.random.default_rng(0))
        self.focal_px = float(camera.camera_matrix[0, 0])

    def vertices_enu(self, pose: Pose) -> np.ndarray:
        """Mesh vertices (V, 3) in the camera's ENU frame."""
        return pose.centre_enu[None, :] + self.look.vertices @ pose.rotation.T

    def sprite(self, pose: Pose) -> tuple[Sprite | None, float]:
        """The aircraft drawn at `pose` (None when out of view) and its transmittance."""
        vertices = self.vertices_enu(pose)
        faces = self.look.faces
        albedo = self.look.albedo_rgb
        if self.look.outward:
            first = vertices[faces[:, 0]]
            normals = np.cross(vertices[faces[:, 1]] - first, vertices[faces[:, 2]] - first)
            facing = np.einsum("ij,ij->i", normals, first) < 0.0
            faces, albedo = faces[facing], albedo[facing]
        u, v, depth = self.camera.enu_to_pixel(vertices[:, 0], vertices[:, 1], vertices[:, 2])
        radiance = shade_faces(vertices, faces, albedo, self.background.lighting)
        distance = float(np.linalg.norm(pose.centre_enu))
        t = float(transmittance(distance, self.visibility_m))
        flux = None
        margin = 2
        if self.lights:
            light_enu = pose.centre_enu[None, :] + self.look.light_positions @ pose.rotation.T
            flux = light_flux_rgb(self.look, pose.rotation[:, 0], light_enu, t, self.focal_px)
            reach = light_reach_px(float(flux.max()), self.background.exposure)
            margin = 2 + int(math.ceil(reach))
            if reach == 0.0:
                flux = None
        sprite = rasterise_mesh(u, v, depth, faces, radiance, self.camera.image_size_px, self.supersample, margin)
        if sprite is not None and flux is not None:
            lu, lv, lz = self.camera.enu_to_pixel(light_enu[:, 0], light_enu[:, 1], light_enu[:, 2])
            keep = lz > 0
            sprite = add_point_lights(sprite, lu[keep], lv[keep], flux[keep])
        return sprite, t

    def render(self, pose: Pose | None, rng: np.random.Generator, truth_xywh: np.ndarray | None = None) -> np.ndarray:
        """One BGR uint8 frame: background, the aircraft at `pose` (None: no aircraft), noise, optional truth box.

        The noisy background is made in one pass; the aircraft is composited over the clean background in its small
        region, which then gets the same frame's noise.
        """
        background = self.background.image_bgr
        noise = self.noise.draw(rng)
        frame = NoiseBank.add(background, noise)
        if pose is not None:
            sprite, t = self.sprite(pose)
            if sprite is not None:
                h, w = sprite.shape
                rows, cols = slice(sprite.y0, sprite.y0 + h), slice(sprite.x0, sprite.x0 + w)
                region = background[rows, cols].copy()
                composite_sprite(region, replace(sprite, x0=0, y0=0), self.background.exposure, t)
                local = None if noise is None else (noise[0][rows, cols], noise[1][rows, cols])
                frame[rows, cols] = NoiseBank.add(region, local)
        if truth_xywh is not None and np.all(np.isfinite(truth_xywh)):
            draw_box(frame, truth_xywh)
        return frame


def draw_box(image_bgr: np.ndarray, xywh: np.ndarray, colour: tuple[int, int, int] = (0, 255, 0)) -> None:
    """Draw a centre/size box (full-frame pixels) one pixel outside its edges, in place."""
    import cv2

    x, y, w, h = (float(value) for value in xywh)
    top_left = (int(math.floor(x - w / 2.0)) - 1, int(math.floor(y - h / 2.0)) - 1)
    bottom_right = (int(math.ceil(x + w / 2.0)) + 1, int(math.ceil(y + h / 2.0)) + 1)
    cv2.rectangle(image_bgr, top_left, bottom_right, colour, 1, cv2.LINE_8)
