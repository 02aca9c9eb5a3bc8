"""Boxes a set of cameras would see of an aircraft at runway-frame positions, and their derivatives.

This is the forward model the geometric baselines invert and the Cramer-Rao bound differentiates. It uses the
simulator's own shape and attitude conventions (`AircraftType.box_points_body`, `body_to_target_enu_rotation`:
body axes -> ENU at the aircraft -> ENU at the camera through ECEF) and the camera model of docs/CONVENTIONS.md section 4, so
on the true position and attitude it reproduces the stored true boxes.

Why not call `CameraModel.enu_to_pixel` point by point: the baselines project S frames x K hull points x 4 positions
per iteration, and `cv2.projectPoints` costs about 1 us per point here (2.5 s per camera for a test set), so
`camera_to_pixel` below evaluates the same OpenCV model (radial k1, k2, k3 and tangential p1, p2) in numpy, ~30x
faster; the tests hold it equal to `cv2.projectPoints` to 1e-6 px, with distortion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from towerkit.geo import RunwayFrame, geodetic_to_enu
from towerkit.camera.attitude import body_to_target_enu_rotation

if TYPE_CHECKING:
    from towerkit.camera import CameraModel

#: Central-difference steps (m) of along, cross, up: small against any range (> 300 m) yet far above float64 noise.
JACOBIAN_STEPS_M: tuple[float, float, float] = (1.0, 0.25, 0.25)
#: Frames per block of the full projection: keeps the (frames, 3, points) temporaries in cache.
CHUNK_FRAMES = 2048


def camera_to_pixel(
    x_cam: np.ndarray, y_cam: np.ndarray, z_cam: np.ndarray, camera_matrix: np.ndarray, distortion: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame coordinates (x right, y down, z forward; any equal shapes) -> pixels (u, v), exactly
    `cv2.projectPoints` with distortion [k1, k2, p1, p2, k3] (OpenCV order)."""
    x, y = np.asarray(x_cam, np.float64) / z_cam, np.asarray(y_cam, np.float64) / z_cam
    k1, k2, p1, p2, k3 = (float(c) for c in np.asarray(distortion, np.float64).ravel()[:5])
    if k1 or k2 or k3 or p1 or p2:
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy = x * y
        x, y = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
    k = np.asarray(camera_matrix, np.float64)
    return k[0, 0] * x + k[0, 1] * y + k[0, 2], k[1, 1] * y + k[1, 2]


@dataclass(frozen=True)
class Attitude:
    """Heading (the body yaw: track + crab), pitch and bank (deg) per frame (S,) (docs/CONVENTIONS.md section 5;
    scalars broadcast)."""

    heading_deg: np.ndarray
    pitch_deg: np.ndarray
    bank_deg: np.ndarray

    @classmethod
    def constant(cls, n: int, heading_deg: float, pitch_deg: float = 0.0, bank_deg: float = 0.0) -> "Attitude":
        return cls(np.full(n, float(heading_deg)), np.full(n, float(pitch_deg)), np.full(n, float(bank_deg)))

    def take(self, index: np.ndarray) -> "Attitude":
        return Attitude(self.heading_deg[index], self.pitch_deg[index], self.bank_deg[index])


@dataclass(frozen=True)
class BoxProjector:
    """Projects the aircraft's box points at runway-frame positions into every camera (slots in `cameras` order)."""

    frame: RunwayFrame
    cameras: tuple["CameraModel", ...]
    points_body: np.ndarray

    @classmethod
    def build(cls, frame: RunwayFrame, cameras: Sequence["CameraModel"], points_body: np.ndarray) -> "BoxProjector":
        points = np.array(points_body, dtype=np.float64).reshape(-1, 3)
        points.setflags(write=False)
        return cls(frame, tuple(cameras), points)

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return tuple(c.id for c in self.cameras)

    @property
    def _points_t(self) -> np.ndarray:
        """(3, K) box points, for one matmul per camera."""
        return np.ascontiguousarray(self.points_body.T)

    def project(
        self,
        runway_m: np.ndarray,
        attitude: Attitude,
        extremes: np.ndarray | None = None,
        rotations: np.ndarray | None = None,
        slots: Sequence[int] | None = None,
    ) -> "ProjectedBoxes":
        """(S, 3) along/cross/up positions -> the boxes every camera sees (see ProjectedBoxes).

        The box is the tight box of the projected points (centre and size). With `extremes` (S, N, 4) from an earlier
        call only those four points per frame and camera are projected: the same box near that position (the
        extreme points do not change under a small move) at a seventeenth of the cost. With `rotations` from an
        earlier call the body-to-camera rotations are reused (a move of metres turns them by ~1e-7 rad). Both serve
        derivatives and line searches. `slots` limits the cameras computed (the others stay NaN).
        """
        pos = np.asarray(runway_m, np.float64).reshape(-1, 3)
        n, n_slots = pos.shape[0], len(self.cameras)
        boxes = np.full((n, n_slots, 4), np.nan)
        in_front = np.zeros((n, n_slots), dtype=bool)
        found = np.zeros((n, n_slots, 4), dtype=np.int64) if extremes is None else np.asarray(extremes)
        turned = np.zeros((n, n_slots, 3, 3)) if rotations is None else np.asarray(rotations)
        if n == 0:
            return ProjectedBoxes(boxes, in_front, found, turned)
        lat, lon, h = self.frame.runway_to_geodetic(pos[:, 0], pos[:, 1], pos[:, 2])
        for j in range(n_slots) if slots is None else slots:
            camera = self.cameras[j]
            e, nn, u = geodetic_to_enu(lat, lon, h, camera.origin)
            centre_cam = np.stack([e, nn, u], axis=1) @ camera.rotation.T
            if rotations is None:
                turned[:, j] = camera.rotation @ body_to_target_enu_rotation(
                    attitude.heading_deg, attitude.pitch_deg, attitude.bank_deg, lat, lon, camera.origin
                ).reshape(n, 3, 3)
            for chunk in range(0, n, CHUNK_FRAMES):
                part = slice(chunk, min(n, chunk + CHUNK_FRAMES))
                self._project_part(camera, centre_cam[part], turned[part, j], found[part, j], boxes[part, j],
                                   in_front[part, j], extremes is None)
        return ProjectedBoxes(boxes, in_front, found, turned)

    def _project_part(
        self, camera: "CameraModel", centre_cam: np.ndarray, to_cam: np.ndarray, found: np.ndarray,
        box: np.ndarray, in_front: np.ndarray, full: bool,
    ) -> None:
        """One camera, one chunk of frames: fills `box`, `in_front` (and, when `full`, `found`) in place."""
        m = centre_cam.shape[0]
        if full:  # one GEMM: (M*3, 3) @ (3, K)
            points = (to_cam.reshape(m * 3, 3) @ self._points_t).reshape(m, 3, -1)
        else:
            points = np.matmul(to_cam, np.swapaxes(self.points_body[found], 1, 2))  # (M, 3, 4)
        points += centre_cam[:, :, None]
        u, v = camera_to_pixel(points[:, 0], points[:, 1], points[:, 2], camera.camera_matrix, camera.distortion)
        if full:
            rows = np.arange(m)
            found[:, 0], found[:, 1], found[:, 2], found[:, 3] = u.argmin(1), u.argmax(1), v.argmin(1), v.argmax(1)
            u_low, u_high = u[rows, found[:, 0]], u[rows, found[:, 1]]
            v_low, v_high = v[rows, found[:, 2]], v[rows, found[:, 3]]
        else:
            u_low, u_high, v_low, v_high = u[:, 0], u[:, 1], v[:, 2], v[:, 3]
        ok = points[:, 2].min(axis=1) > 0.0
        box[:, 0], box[:, 1] = (u_low + u_high) / 2.0, (v_low + v_high) / 2.0
        box[:, 2], box[:, 3] = u_high - u_low, v_high - v_low
        box[~ok] = np.nan
        in_front[:] = ok

    def boxes(self, runway_m: np.ndarray, attitude: Attitude) -> np.ndarray:
        """(S, 3) positions -> (S, N, 4) boxes (NaN where a point is behind the camera)."""
        return self.project(runway_m, attitude).boxes

    def jacobian(
        self, runway_m: np.ndarray, attitude: Attitude, steps_m: Sequence[float] = JACOBIAN_STEPS_M,
        at: "ProjectedBoxes | None" = None, central: bool = True,
    ) -> np.ndarray:
        """d(box)/d(along, cross, up): (S, N, 4, 3) px per metre by finite differences through `project`
        (central by default; forward differences from `at`, the projection at `runway_m`, halve the cost)."""
        pos = np.asarray(runway_m, np.float64).reshape(-1, 3)
        if at is None:
            at = self.project(pos, attitude)
        base = at.boxes
        columns = []
        for axis, step in enumerate(steps_m):
            offset = np.zeros(3)
            offset[axis] = step
            plus = self.project(pos + offset, attitude, at.extremes, at.rotations).boxes
            if central:
                minus = self.project(pos - offset, attitude, at.extremes, at.rotations).boxes
                columns.append((plus - minus) / (2.0 * step))
            else:
                columns.append((plus - base) / step)
        return np.stack(columns, axis=-1)


@dataclass(frozen=True)
class ProjectedBoxes:
    """boxes (S, N, 4) x, y, w, h px (NaN where a point is behind the camera); in_front (S, N); extremes (S, N, 4):
    indices into `points_body` of the points at the box's left, right, top and bottom edges; rotations (S, N, 3, 3):
    body axes -> camera axes."""

    boxes: np.ndarray
    in_front: np.ndarray
    extremes: np.ndarray
    rotations: np.ndarray
