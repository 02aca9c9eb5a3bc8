"""The camera model of docs/CONVENTIONS.md section 4: ENU at the camera, OpenCV axes, `cv2.projectPoints` with distortion.

Forward f = (sin A cos E, cos A cos E, sin E); right r0 = (cos A, -sin A, 0); down d0 = f x r0; roll rho gives
r = r0 cos rho + d0 sin rho, d = f x r. Camera x = right, y = down, z = forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from towerkit.descriptors.models import Airport, Camera
from towerkit.geo.frames import geodetic_to_enu


def camera_rotation_from_enu(azimuth_deg: float, elevation_deg: float, roll_deg: float) -> np.ndarray:
    """3x3 rotation whose rows are the camera's right, down and forward axes in ENU (ENU vector -> camera vector)."""
    a, e, rho = (math.radians(v) for v in (azimuth_deg, elevation_deg, roll_deg))
    forward = np.array([math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)])
    right0 = np.array([math.cos(a), -math.sin(a), 0.0])
    down0 = np.cross(forward, right0)
    right = right0 * math.cos(rho) + down0 * math.sin(rho)
    down = np.cross(forward, right)
    return np.stack([right, down, forward])


@dataclass(frozen=True)
class CameraModel:
    """One camera's projection, built from its descriptor and its airport (for the geoid undulation)."""

    camera: Camera
    origin: tuple[float, float, float]
    rotation: np.ndarray = field(repr=False)
    camera_matrix: np.ndarray = field(repr=False)
    distortion: np.ndarray = field(repr=False)

    @classmethod
    def from_descriptor(cls, camera: Camera, airport: Airport) -> "CameraModel":
        position, orientation, k = camera.position, camera.orientation, camera.intrinsics
        origin = (position.lat_deg, position.lon_deg, airport.ellipsoidal_height_m(position.height_m))
        rotation = camera_rotation_from_enu(orientation.azimuth_deg, orientation.elevation_deg, orientation.roll_deg)
        matrix = np.array([[k.fx_px, 0.0, k.cx_px], [0.0, k.fy_px, k.cy_px], [0.0, 0.0, 1.0]])
        for array in (rotation, matrix):
            array.setflags(write=False)
        distortion = np.asarray(camera.distortion, dtype=np.float64)
        distortion.setflags(write=False)
        return cls(camera, origin, rotation, matrix, distortion)

    @property
    def id(self) -> str:
        return self.camera.id

    @property
    def image_size_px(self) -> tuple[int, int]:
        """(width_px, height_px)."""
        return (self.camera.intrinsics.width_px, self.camera.intrinsics.height_px)

    @property
    def rvec(self) -> np.ndarray:
        return cv2.Rodrigues(np.ascontiguousarray(self.rotation))[0]

    def enu_to_camera(self, e_m: np.ndarray, n_m: np.ndarray, u_m: np.ndarray) -> np.ndarray:
        """ENU (m, at the camera) -> camera-frame points (N, 3): x right, y down, z forward."""
        points = np.stack([np.ravel(e_m), np.ravel(n_m), np.ravel(u_m)], axis=1).astype(np.float64)
        return points @ self.rotation.T

    def enu_to_pixel(
        self, e_m: np.ndarray | float, n_m: np.ndarray | float, u_m: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ENU (m, at the camera) -> pixel u, v (with distortion, via cv2.projectPoints) and forward depth z (m)."""
        shape = np.shape(np.asarray(e_m) + np.asarray(n_m) + np.asarray(u_m))
        points = np.stack([np.ravel(np.broadcast_to(v, shape)) for v in (e_m, n_m, u_m)], axis=1).astype(np.float64)
        if points.shape[0] == 0:
            empty = np.zeros(shape)
            return empty, empty.copy(), empty.copy()
        pixels, _ = cv2.projectPoints(points.reshape(-1, 1, 3), self.rvec, np.zeros(3), self.camera_matrix, self.distortion)
        depth = points @ self.rotation[2]
        pixels = pixels.reshape(-1, 2)
        return pixels[:, 0].reshape(shape), pixels[:, 1].reshape(shape), depth.reshape(shape)

    def geodetic_to_pixel(
        self, lat_deg: np.ndarray | float, lon_deg: np.ndarray | float, h_ell_m: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic (deg, deg, ellipsoidal m) -> pixel u, v and depth z, through pyproj ENU at the camera."""
        return self.enu_to_pixel(*geodetic_to_enu(lat_deg, lon_deg, h_ell_m, self.origin))

    def pixel_to_ray_enu(self, u_px: np.ndarray | float, v_px: np.ndarray | float) -> np.ndarray:
        """Pixels -> unit viewing rays (N, 3) in ENU at the camera (distortion removed with cv2.undistortPoints)."""
        pixels = np.stack([np.ravel(u_px), np.ravel(v_px)], axis=1).astype(np.float64).reshape(-1, 1, 2)
        normalised = cv2.undistortPoints(pixels, self.camera_matrix, self.distortion).reshape(-1, 2)
        rays = np.concatenate([normalised, np.ones((normalised.shape[0], 1))], axis=1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        return rays @ self.rotation

    def ray_enu_to_pixel(self, rays_enu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Viewing rays (N, 3) in ENU -> pixels (the inverse of pixel_to_ray_enu)."""
        rays = np.asarray(rays_enu, dtype=np.float64).reshape(-1, 3)
        return self.enu_to_pixel(rays[:, 0], rays[:, 1], rays[:, 2])

    def in_image(self, u_px: np.ndarray, v_px: np.ndarray) -> np.ndarray:
        """Whether pixels fall inside the image (pixel (0,0) is the centre of the top-left pixel)."""
        width, height = self.image_size_px
        u, v = np.asarray(u_px), np.asarray(v_px)
        return (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)

    def is_visible(self, u_px: np.ndarray, v_px: np.ndarray, z_m: np.ndarray) -> np.ndarray:
        """docs/CONVENTIONS.md section 4: visible when in front of the camera (z > 0) and inside the image. No refraction."""
        return (np.asarray(z_m) > 0.0) & self.in_image(u_px, v_px)
