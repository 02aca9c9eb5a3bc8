"""What a box means in the runway frame, from the camera's descriptor: the geometry the anchored model is built on.

The paper's calibration net learns each camera's pose from data; trained on approaches that follow one glide path,
it can just as well learn "elevation angle -> range along that path", which turns a few metres of height offset
into hundreds of metres of along-track error (issue 17). The geometry-anchored model (`NetworkConfig.anchor =
"geometric"`) therefore computes, inside each camera's calibration graph and from its descriptor, what the box
says by physics alone:

- the viewing ray of the box centre (OpenCV's iterative undistortion, five steps, as `cv2.undistortPoints`), rotated
  into the runway's Cartesian frame (ENU at the threshold turned to the landing course; exact, through ECEF);
- the range from the box width: r = span / (w / fx), with `span` the camera's effective aircraft width fitted on
  its training boxes (median of true range x angular width: it absorbs the detector's box convention too);
- the monocular point M = C + r d + o, where o is the camera's fitted offset of the aircraft's reference point from
  the ray through the box centre (median over training boxes: the silhouette's middle is metres from the body
  origin, a bias that would otherwise stay in every triangulation), and its one-sigma spread across the ray (r * centre sigma / fx) and along it
  (r * (size sigma + frac * w) / w), from the detector noise model.

`GeometricFront` returns these as 9 numbers per box in the normalised target space (M: 3, d: 3, log sigmas: 2,
and the box's log aspect log(h / w), which tells the attitude and so how the span and the box centre sit);
the anchored estimator fuses the used cameras' points by weighted least squares and learns only a correction.
A learnable pose correction (three small angles, zero at start) lets `camera add` re-fit a bumped camera's pose
from recorded boxes without a new descriptor.

The runway's Cartesian frame differs from the runway frame (azimuthal equidistant + ellipsoidal height) by the
earth's curvature in height, (along^2 + cross^2) / 2R (27 m at 10 NM), which `cartesian_to_runway` adds; the
horizontal coordinates differ by the factor 1 + up / R (3 m at 10 NM and 1,000 m), left to the learned correction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from towerkit.descriptors import Airport, Camera
from towerkit.geo import RunwayFrame, enu_to_enu_rotation, geodetic_to_enu

#: Mean earth radius (m) for the curvature term between the Cartesian and the runway frame.
EARTH_RADIUS_M = 6_371_008.8
#: Numbers per box the geometric front appends to a camera's feature vector.
GEOMETRIC_DIMS = 9
#: OpenCV's cv2.undistortPoints default iteration count.
UNDISTORT_ITERATIONS = 5


@dataclass(frozen=True, eq=False)
class CameraPose:
    """A camera in the runway's Cartesian frame: `position_m` (3,), `rotation` (3, 3) taking camera-frame
    directions (x right, y down, z forward) to (along, cross, up), the 3x3 camera matrix and 5 distortion terms."""

    position_m: np.ndarray
    rotation: np.ndarray
    camera_matrix: np.ndarray
    distortion: np.ndarray

    @classmethod
    def of(cls, camera: Camera, airport: Airport, runway: str) -> "CameraPose":
        from towerkit.camera import CameraModel

        model = CameraModel.from_descriptor(camera, airport)
        frame = RunwayFrame.of(airport, runway)
        to_course = course_rotation(frame)
        east, north, up = geodetic_to_enu(*model.origin, frame.origin)
        position = to_course @ np.array([float(np.ravel(east)[0]), float(np.ravel(north)[0]), float(np.ravel(up)[0])])
        # camera -> ENU at the camera (rotation maps ENU to camera) -> ENU at the threshold -> runway axes
        rotation = to_course @ enu_to_enu_rotation(model.origin, frame.origin) @ model.rotation.T
        distortion = np.zeros(5)
        terms = np.asarray(model.distortion, np.float64).ravel()[:5]
        distortion[: len(terms)] = terms
        return cls(position, rotation, np.asarray(model.camera_matrix, np.float64), distortion)


def course_rotation(frame: RunwayFrame) -> np.ndarray:
    """ENU at the threshold -> (along, cross, up): along the landing course, cross to its right."""
    psi = math.radians(frame.runway.course_deg)
    s, c = math.sin(psi), math.cos(psi)
    return np.array([[s, c, 0.0], [c, -s, 0.0], [0.0, 0.0, 1.0]])


def cartesian_to_runway(points_m: np.ndarray) -> np.ndarray:
    """(..., 3) runway-Cartesian points -> runway frame (height above the curved earth: + d^2 / 2R)."""
    p = np.asarray(points_m, np.float64)
    out = p.copy()
    out[..., 2] = p[..., 2] + (p[..., 0] ** 2 + p[..., 1] ** 2) / (2.0 * EARTH_RADIUS_M)
    return out


def runway_to_cartesian(points_m: np.ndarray) -> np.ndarray:
    """The inverse of `cartesian_to_runway` (same horizontal coordinates)."""
    p = np.asarray(points_m, np.float64)
    out = p.copy()
    out[..., 2] = p[..., 2] - (p[..., 0] ** 2 + p[..., 1] ** 2) / (2.0 * EARTH_RADIUS_M)
    return out


def fit_effective_span_m(pose: CameraPose, boxes_px: np.ndarray, runway_m: np.ndarray) -> float:
    """The camera's effective aircraft width: median over training boxes of true range x angular width (w / fx).

    runway_m (S, 3) are the true positions (along, cross, up) of the (S, 4) boxes."""
    return effective_span_m(pose.position_m, float(pose.camera_matrix[0, 0]), boxes_px, runway_m)


def effective_span_m(position_m: np.ndarray, fx_px: float, boxes_px: np.ndarray, runway_m: np.ndarray) -> float:
    """`fit_effective_span_m` for a camera at `position_m` (runway Cartesian) with focal length `fx_px`."""
    points = runway_to_cartesian(runway_m)
    ranges = np.linalg.norm(points - np.asarray(position_m, np.float64)[None, :], axis=1)
    angular = np.asarray(boxes_px, np.float64)[:, 2] / fx_px
    ok = np.isfinite(ranges) & np.isfinite(angular) & (angular > 0)
    if not ok.any():
        raise ValueError("no finite box to fit the effective span on")
    return float(np.median(ranges[ok] * angular[ok]))


def fit_centre_offset_m(front: "GeometricFront", boxes_px: np.ndarray, runway_m: np.ndarray) -> np.ndarray:
    """(3,) median offset (runway frame, m) of the true position from the ray through each training box's centre:
    where the aircraft's reference point sits relative to what the box centre points at."""
    with torch.no_grad():
        rays = front.rays(torch.as_tensor(np.asarray(boxes_px, np.float32))).numpy()
    relative = runway_to_cartesian(runway_m) - front.position_m.numpy()[None, :]
    across = relative - (relative * rays).sum(axis=1, keepdims=True) * rays
    ok = np.isfinite(across).all(axis=1)
    return np.median(across[ok], axis=0) if ok.any() else np.zeros(3)


class GeometricFront(nn.Module):
    """Pixel boxes (B, 4) -> (B, 9) geometry in the normalised target space (module docstring).

    Buffers hold the pose, intrinsics, noise model, effective span and the target normalisation, so the exported
    calibration graph carries them; `pose_correction` (3 small angles, rad) is the only parameter."""

    def __init__(self, pose: CameraPose | None = None) -> None:
        super().__init__()
        self.register_buffer("position_m", torch.zeros(3, dtype=torch.float64))
        self.register_buffer("rotation", torch.eye(3, dtype=torch.float64))
        self.register_buffer("intrinsics", torch.tensor([1000.0, 1000.0, 0.0, 0.0], dtype=torch.float64))  # fx fy cx cy
        self.register_buffer("distortion", torch.zeros(5, dtype=torch.float64))
        self.register_buffer("span_m", torch.tensor(30.0, dtype=torch.float64))
        self.register_buffer("centre_offset_m", torch.zeros(3, dtype=torch.float64))
        self.register_buffer("noise", torch.tensor([0.5, 0.5, 0.03], dtype=torch.float64))  # centre px, size px, frac
        self.register_buffer("anchor_mean_m", torch.zeros(3, dtype=torch.float64))
        # placeholder until set_fit: a typical along-track scale keeps an unfitted model's features unit-sized
        self.register_buffer("anchor_scale_m", torch.tensor(5000.0, dtype=torch.float64))
        self.pose_correction = nn.Parameter(torch.zeros(3))
        if pose is not None:
            self.set_pose(pose)

    def set_pose(self, pose: CameraPose) -> None:
        k = pose.camera_matrix
        with torch.no_grad():
            self.position_m.copy_(torch.as_tensor(pose.position_m, dtype=torch.float64))
            self.rotation.copy_(torch.as_tensor(pose.rotation, dtype=torch.float64))
            self.intrinsics.copy_(torch.tensor([k[0, 0], k[1, 1], k[0, 2], k[1, 2]], dtype=torch.float64))
            self.distortion.copy_(torch.as_tensor(pose.distortion, dtype=torch.float64))

    def set_fit(self, span_m: float, noise: tuple[float, float, float], mean_m: np.ndarray, scale_m: float,
                centre_offset_m: np.ndarray | None = None) -> None:
        """Install what training fits: the effective span, the noise model, the target normalisation and the
        reference point's offset from the box-centre ray."""
        with torch.no_grad():
            self.span_m.fill_(float(span_m))
            self.centre_offset_m.copy_(torch.as_tensor(np.zeros(3) if centre_offset_m is None else centre_offset_m))
            self.noise.copy_(torch.tensor(noise, dtype=torch.float64))
            self.anchor_mean_m.copy_(torch.as_tensor(np.asarray(mean_m, np.float64)))
            self.anchor_scale_m.fill_(float(scale_m))

    def rays(self, boxes_px: torch.Tensor) -> torch.Tensor:
        """(B, 4) boxes -> (B, 3) unit rays of the box centres in the runway's Cartesian frame (float64)."""
        b = boxes_px.to(torch.float64)
        fx, fy, cx, cy = self.intrinsics[0], self.intrinsics[1], self.intrinsics[2], self.intrinsics[3]
        k1, k2, p1, p2, k3 = (self.distortion[i] for i in range(5))
        x_d, y_d = (b[:, 0] - cx) / fx, (b[:, 1] - cy) / fy
        x, y = x_d, y_d
        for _ in range(UNDISTORT_ITERATIONS):  # cv2.undistortPoints' fixed-point iteration
            r2 = x * x + y * y
            inverse_radial = 1.0 / (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2)
            dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            x, y = (x_d - dx) * inverse_radial, (y_d - dy) * inverse_radial
        ray = torch.stack([x, y, torch.ones_like(x)], dim=1)
        ray = ray / torch.linalg.vector_norm(ray, dim=1, keepdim=True)
        # First-order small rotation (the correction stays well under a degree), then the fixed pose.
        corrected = ray + torch.cross(self.pose_correction.to(torch.float64).expand_as(ray), ray, dim=1)
        corrected = corrected / torch.linalg.vector_norm(corrected, dim=1, keepdim=True)
        return corrected @ self.rotation.T

    def forward(self, boxes_px: torch.Tensor) -> torch.Tensor:
        b = boxes_px.to(torch.float64)
        d = self.rays(boxes_px)
        width = b[:, 2].clamp_min(0.5)
        range_m = self.span_m * self.intrinsics[0] / width
        point = self.position_m + range_m.unsqueeze(1) * d + self.centre_offset_m
        up = point[:, 2] + (point[:, 0] ** 2 + point[:, 1] ** 2) / (2.0 * EARTH_RADIUS_M)
        point = torch.stack([point[:, 0], point[:, 1], up], dim=1)
        sigma_across = range_m * self.noise[0] / self.intrinsics[0]
        sigma_along = range_m * (self.noise[1] + self.noise[2] * width) / width
        scale = self.anchor_scale_m
        out = torch.cat([
            (point - self.anchor_mean_m) / scale,
            d,
            torch.log(sigma_across / scale).unsqueeze(1),
            torch.log(sigma_along / scale).unsqueeze(1),
            torch.log(b[:, 3].clamp_min(0.5) / width).unsqueeze(1),
        ], dim=1)
        return out.to(torch.float32)


def _solve3(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) @ x = (B, 3) by the adjugate (exports to ONNX as plain arithmetic; float64 callers)."""
    c00 = a[:, 1, 1] * a[:, 2, 2] - a[:, 1, 2] * a[:, 2, 1]
    c01 = a[:, 1, 2] * a[:, 2, 0] - a[:, 1, 0] * a[:, 2, 2]
    c02 = a[:, 1, 0] * a[:, 2, 1] - a[:, 1, 1] * a[:, 2, 0]
    c10 = a[:, 0, 2] * a[:, 2, 1] - a[:, 0, 1] * a[:, 2, 2]
    c11 = a[:, 0, 0] * a[:, 2, 2] - a[:, 0, 2] * a[:, 2, 0]
    c12 = a[:, 0, 1] * a[:, 2, 0] - a[:, 0, 0] * a[:, 2, 1]
    c20 = a[:, 0, 1] * a[:, 1, 2] - a[:, 0, 2] * a[:, 1, 1]
    c21 = a[:, 0, 2] * a[:, 1, 0] - a[:, 0, 0] * a[:, 1, 2]
    c22 = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    det = a[:, 0, 0] * c00 + a[:, 0, 1] * c01 + a[:, 0, 2] * c02
    x0 = c00 * b[:, 0] + c10 * b[:, 1] + c20 * b[:, 2]
    x1 = c01 * b[:, 0] + c11 * b[:, 1] + c21 * b[:, 2]
    x2 = c02 * b[:, 0] + c12 * b[:, 1] + c22 * b[:, 2]
    return torch.stack([x0, x1, x2], dim=1) / det.unsqueeze(1)


#: Weak prior (normalised units) that keeps the fusion solvable with no used camera (such rows are discarded).
_PRIOR_SIGMA = 100.0


def _information(geometry: torch.Tensor, used: torch.Tensor,
                 unit_rays: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Per view information (B, N, 3, 3) of the used views (zero for the others) and their points (B, N, 3), float64.

    `unit_rays` renormalises the float32 rays in float64 first: 1 - |d|^2 of about 1e-7 times an across weight of
    about 1e8 would otherwise leak a few per cent of across information into the along direction (harmless to the
    fused point of one view, which is its own point whatever the weights, but not to a spread)."""
    g = geometry.to(torch.float64)
    point, d = g[..., 0:3], g[..., 3:6]
    if unit_rays:
        d = d / torch.linalg.vector_norm(d, dim=-1, keepdim=True).clamp_min(1e-12)
    w_across, w_along = torch.exp(-2.0 * g[..., 6]), torch.exp(-2.0 * g[..., 7])
    outer = d.unsqueeze(-1) * d.unsqueeze(-2)  # (B, N, 3, 3)
    eye = torch.eye(3, dtype=torch.float64)
    info = (eye - outer) * w_across[..., None, None] + outer * w_along[..., None, None]
    return info * used.to(torch.float64)[..., None, None], point


def fuse_views(geometry: torch.Tensor, used: torch.Tensor) -> torch.Tensor:
    """The used cameras' monocular points fused by weighted least squares: (B, N, 9), (B, N) -> (B, 3) float32.

    Each view is a Gaussian cigar along its ray: information (I - d d^T) / s_across^2 + d d^T / s_along^2. Two
    cameras triangulate across their rays; one camera gives its own point."""
    info, point = _information(geometry, used)
    a = info.sum(dim=1) + torch.eye(3, dtype=torch.float64) / _PRIOR_SIGMA**2
    b = torch.matmul(info, point.unsqueeze(-1)).squeeze(-1).sum(dim=1)
    return _solve3(a, b).to(torch.float32)


def fused_spread(geometry: torch.Tensor, used: torch.Tensor) -> torch.Tensor:
    """(B, 1) RMS spread of the fused point: sqrt(trace of the inverse of the summed information), in the normalised
    units of the geometry (the triangulation across the rays included)."""
    info, _ = _information(geometry, used, unit_rays=True)
    eye = torch.eye(3, dtype=torch.float64)
    a = info.sum(dim=1) + eye / _PRIOR_SIGMA**2
    trace = sum(_solve3(a, eye[i].expand(a.shape[0], 3))[:, i] for i in range(3))
    return torch.sqrt(trace.clamp_min(1e-24)).unsqueeze(1).to(torch.float32)
