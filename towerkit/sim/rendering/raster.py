"""Rasterise a projected triangle mesh into a small anti-aliased sprite (painter's algorithm, Lambertian shading).

Only the region of interest around the aircraft is drawn, at `supersample` times the camera resolution, then box-
filtered down with cv2.resize(INTER_AREA): each output pixel's alpha is the fraction of it the aircraft covers (to
~1 % on average, OpenCV's inclusive fill rule corrected), so a 10 NM target of a few pixels fades in smoothly
instead of popping between pixel patterns, and its contrast is not inflated by the fill rule.
Colours stay scene-linear radiance; the caller applies extinction, exposure and compositing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from towerkit.sim.rendering.sky import Lighting

NEAR_M = 1.0  # faces with a vertex closer than this (or behind the camera) are not drawn
MAX_CANVAS_PX = 2_000_000  # cap on the supersampled canvas (the supersampling drops for very close aircraft)
_SHIFT = 4  # fixed-point fraction bits for cv2 polygon vertices (1/16 canvas pixel)


@dataclass(frozen=True)
class Sprite:
    """An aircraft drawn into a region of the frame: rows y0.., columns x0.. of the full image.

    `premult` (h, w, 3) is scene-linear radiance times coverage; `alpha` (h, w) is the coverage in [0, 1];
    `emission` (h, w, 3) is light emitted towards the camera (lights), added on top, scene-linear.
    """

    x0: int
    y0: int
    premult: np.ndarray
    alpha: np.ndarray
    emission: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.alpha.shape  # type: ignore[return-value]


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (F, 3) of triangles (right-hand rule on the vertex order; zero for degenerate faces)."""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    return np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)


def shade_faces(
    vertices_enu: np.ndarray,
    faces: np.ndarray,
    albedo_rgb: np.ndarray,
    lighting: Lighting,
    ground_albedo: float = 0.1,
) -> np.ndarray:
    """Lambertian radiance (F, 3) of each face seen from the ENU origin (the camera).

    Normals are turned towards the camera (two-sided lighting: correct for thin wings and for closed hulls alike,
    since the painter's algorithm overdraws the far side). Light: the sun (`lighting.sun_rgb` times the cosine),
    the sky dome from above and light reflected by the ground from below, both split by the normal's up component.
    """
    normals = face_normals(vertices_enu, faces)
    centroids = vertices_enu[faces].mean(axis=1)
    flip = np.einsum("ij,ij->i", normals, centroids) > 0.0
    normals = np.where(flip[:, None], -normals, normals)
    sun_cos = np.clip(normals @ lighting.sun_direction_enu, 0.0, None)[:, None]
    up = normals[:, 2:3]
    ground_radiance = ground_albedo * lighting.ground_irradiance_rgb()
    ambient = lighting.sky_ambient_rgb * (0.5 + 0.5 * up) + ground_radiance * (0.5 - 0.5 * up)
    albedo = np.broadcast_to(np.asarray(albedo_rgb, dtype=np.float64), (faces.shape[0], 3))
    return albedo * (lighting.sun_rgb * sun_cos + ambient)


def sprite_supersample(width_px: float, height_px: float, requested: int) -> int:
    """Supersampling factor: 8 for tiny targets (thin wings at 10 NM), the requested one otherwise, and less when
    the canvas would pass MAX_CANVAS_PX."""
    factor = 8 if max(width_px, height_px) < 48 else requested
    area = max(width_px * height_px, 1.0)
    return int(max(1, min(factor, math.floor(math.sqrt(MAX_CANVAS_PX / area)))))


def rasterise_mesh(
    u_px: np.ndarray,
    v_px: np.ndarray,
    depth_m: np.ndarray,
    faces: np.ndarray,
    face_rgb: np.ndarray,
    image_size_px: tuple[int, int],
    supersample: int = 4,
    margin_px: int = 2,
) -> Sprite | None:
    """Draw projected triangles (vertex pixels u, v and forward depth) far-to-near into an anti-aliased sprite.

    Returns None when nothing of the mesh is in front of the camera and inside the image.
    """
    import cv2

    width, height = image_size_px
    front = depth_m[faces].min(axis=1) > NEAR_M
    faces = faces[front]
    colours = np.asarray(face_rgb, dtype=np.float64)[front]
    if faces.shape[0] == 0:
        return None
    used = np.unique(faces)
    u_min, u_max = float(u_px[used].min()), float(u_px[used].max())
    v_min, v_max = float(v_px[used].min()), float(v_px[used].max())
    x0 = max(int(math.floor(u_min)) - margin_px, 0)
    y0 = max(int(math.floor(v_min)) - margin_px, 0)
    x1 = min(int(math.ceil(u_max)) + margin_px, width - 1)
    y1 = min(int(math.ceil(v_max)) + margin_px, height - 1)
    if x1 < x0 or y1 < y0:
        return None
    w, h = x1 - x0 + 1, y1 - y0 + 1
    scale = sprite_supersample(u_max - u_min, v_max - v_min, supersample)
    # Canvas coordinate of a full-frame pixel coordinate (pixel (0, 0) is the centre of the top-left pixel), plus
    # half a canvas pixel that centres OpenCV's fill rule once the erosion below has trimmed it.
    cu = (u_px - x0 + 0.5) * scale * (1 << _SHIFT)
    cv = (v_px - y0 + 0.5) * scale * (1 << _SHIFT)
    limit = float(1 << 28)  # keep fixed-point coordinates of far off-canvas vertices inside int32
    points = np.stack([np.clip(cu, -limit, limit), np.clip(cv, -limit, limit)], axis=1).round().astype(np.int32)
    triangles = points[faces]
    order = np.argsort(-depth_m[faces].mean(axis=1), kind="stable")
    # Colour and coverage in one 4-channel canvas, drawn face by face far to near (painter's algorithm).
    canvas = np.zeros((h * scale, w * scale, 4), dtype=np.float32)
    colour_list = [(*c, 1.0) for c in colours.tolist()]
    for index in order:
        cv2.fillConvexPoly(canvas, triangles[index], colour_list[index], cv2.LINE_8, _SHIFT)
    # OpenCV fills every pixel from round(left) to round(right) and round(top) to round(bottom) inclusive: one pixel
    # too many per run on average. Dropping the last pixel of each run (erosion by a 2x2 kernel anchored top-left)
    # makes the expected coverage equal the true area, slivers thinner than a canvas pixel included.
    covered = cv2.erode(
        canvas[..., 3], np.ones((2, 2), np.uint8), anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0
    )
    canvas *= covered[..., None]
    if scale > 1:
        canvas = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA)
    canvas = canvas.reshape(h, w, 4)
    mask = canvas[..., 3]
    canvas = np.ascontiguousarray(canvas[..., :3])
    return Sprite(x0=x0, y0=y0, premult=canvas, alpha=np.clip(mask, 0.0, 1.0))


def light_sigma_px(total_flux: float, core_sigma_px: float = 0.6) -> float:
    """Spread of a light's spot: the core PSF, blooming with the square root of the flux above 1."""
    return core_sigma_px * math.sqrt(max(1.0, total_flux))


def light_reach_px(total_flux: float, exposure: float, core_sigma_px: float = 0.6, floor: float = 1.5e-4) -> float:
    """Radius (px) beyond which a light's spot adds under `floor` display-linear light (half an 8-bit code even on
    black), so a region this much larger than the aircraft shows the whole glow; 0 for lights too faint to see."""
    sigma = light_sigma_px(total_flux, core_sigma_px)
    peak = total_flux * exposure / (2.0 * math.pi * sigma * sigma)
    return sigma * math.sqrt(2.0 * math.log(peak / floor)) if peak > floor else 0.0


def add_point_lights(
    sprite: Sprite,
    u_px: np.ndarray,
    v_px: np.ndarray,
    flux_rgb: np.ndarray,
    core_sigma_px: float = 0.6,
) -> Sprite:
    """A copy of `sprite` with point lights (Gaussian spots of total flux `flux_rgb` (K, 3), scene-linear radiance
    times pixels) added to its emission; bright lights bloom wider (sigma grows with the square root of the flux
    above 1). Spots outside the sprite's region are cut at its edge."""
    h, w = sprite.shape
    emission = np.zeros((h, w, 3), dtype=np.float32) if sprite.emission is None else sprite.emission.copy()
    ys, xs = np.mgrid[0:h, 0:w]
    xs = xs + sprite.x0
    ys = ys + sprite.y0
    for u, v, flux in zip(np.ravel(u_px), np.ravel(v_px), np.asarray(flux_rgb, dtype=np.float64).reshape(-1, 3)):
        total = float(flux.max())
        if not np.isfinite(u) or total <= 0.0:
            continue
        sigma = light_sigma_px(total, core_sigma_px)
        spot = np.exp(-((xs - u) ** 2 + (ys - v) ** 2) / (2.0 * sigma * sigma)) / (2.0 * math.pi * sigma * sigma)
        emission += (spot[..., None] * flux[None, None, :]).astype(np.float32)
    return Sprite(sprite.x0, sprite.y0, sprite.premult, sprite.alpha, emission)
