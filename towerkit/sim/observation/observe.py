"""What a camera sees of a trajectory: the aircraft's true bounding box per sample (docs/CONVENTIONS.md sections 4-5).

The chain, vectorised over all N samples and K shape points, exact at every step:
1. aircraft position -> ENU at the camera (one pyproj call for the N positions);
2. shape points, body axes -> ENU at the aircraft (attitude) -> ENU at the camera (rotation through ECEF); a rigid
   offset needs no further geodesy, so camera ENU = position + rotated offset (identical to converting every point
   through pyproj, as the tests check);
3. camera ENU -> pixels with `CameraModel.enu_to_pixel` (cv2.projectPoints, one call per camera). Projecting all
   N x K points through OpenCV costs ~0.4 us a point, so the box's four extreme points per sample are first picked
   with the same lens model in numpy (`lens_pixels`, checked against OpenCV in the tests), and only those 4 N points
   go through cv2.projectPoints: the stored numbers are OpenCV's.

Box convention: the tight axis-aligned box of the projected shape points, which are the convex-hull vertices of the
type's mesh (`AircraftType.box_points_body`; for an undistorted lens this is exactly the box of every mesh vertex, so
it is the box of the rendered silhouette). `x_px, y_px` = the centre of that box ((min + max) / 2 per axis, pixel
(0, 0) the centre of the top-left pixel), `w_px, h_px` = max - min. Visible: every shape point in front of the camera
(z > 0), the box centre inside the image and the box at least `MIN_VISIBLE_WIDTH_PX` wide. Boxes are NaN where a
point is behind the camera (a projection through the camera centre means nothing).
"""

from __future__ import annotations

import numpy as np

from towerkit.camera import CameraModel
from towerkit.geo import geodetic_to_enu
from towerkit.sim.flight.aircraft import AircraftType
from towerkit.camera.attitude import body_to_target_enu_rotation
from towerkit.sim.flight.trajectory import Trajectory

MIN_VISIBLE_WIDTH_PX = 3.0


def camera_poses(trajectory: Trajectory, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: the aircraft origin in the camera's ENU frame (N, 3), metres, and the rotation (N, 3, 3) taking
    body-axis vectors to the camera's ENU frame. A body point p is at centre + rotation @ p in camera ENU.

    The body yaw is the heading (where the nose points), not the track: in a crosswind the aircraft crabs, and the
    camera sees the fuselage at that angle."""
    centres = np.stack(geodetic_to_enu(trajectory.lat_deg, trajectory.lon_deg, trajectory.h_ell_m, camera.origin), axis=-1)
    rotations = body_to_target_enu_rotation(
        trajectory.heading_deg, trajectory.pitch_deg, trajectory.bank_deg, trajectory.lat_deg, trajectory.lon_deg, camera.origin
    )
    return centres.reshape(-1, 3), rotations.reshape(-1, 3, 3)


def lens_pixels(points_camera: np.ndarray, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's pinhole + (k1, k2, p1, p2, k3) distortion model in numpy, for camera-frame points (..., 3).

    Used to choose which points bound a box; the box values themselves come from cv2.projectPoints.
    """
    x, y, z = points_camera[..., 0], points_camera[..., 1], points_camera[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xn, yn = x / z, y / z
    k1, k2, p1, p2, k3 = (float(c) for c in camera.distortion)
    if k1 or k2 or p1 or p2 or k3:
        r2 = xn * xn + yn * yn
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
        yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
        xn, yn = xd, yd
    k = camera.camera_matrix
    return k[0, 0] * xn + k[0, 1] * yn + k[0, 2], k[1, 1] * yn + k[1, 2]


def project_shape(
    centres_enu: np.ndarray, rotations: np.ndarray, points_body: np.ndarray, camera: CameraModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels u, v and depth z, each (N, K), of K body points for N poses, every point through cv2.projectPoints.

    The reference path (slow for many points); `observe_boxes` gives the same boxes from 4 points per sample.
    """
    points_body = np.asarray(points_body, dtype=np.float64).reshape(-1, 3)
    enu = centres_enu[:, None, :] + np.matmul(rotations, points_body.T).transpose(0, 2, 1)
    n, k = enu.shape[0], enu.shape[1]
    u, v, z = camera.enu_to_pixel(enu[..., 0].ravel(), enu[..., 1].ravel(), enu[..., 2].ravel())
    return u.reshape(n, k), v.reshape(n, k), z.reshape(n, k)


def boxes_from_pixels(
    u: np.ndarray, v: np.ndarray, z: np.ndarray, camera: CameraModel
) -> tuple[np.ndarray, np.ndarray]:
    """(N, K) projected points -> (xywh (N, 4) tight boxes, NaN where a point is behind the camera; visible (N,))."""
    in_front = np.all(z > 0.0, axis=1)
    if u.shape[1] == 0:
        return np.full((u.shape[0], 4), np.nan), np.zeros(u.shape[0], dtype=bool)
    u_min, u_max = u.min(axis=1), u.max(axis=1)
    v_min, v_max = v.min(axis=1), v.max(axis=1)
    xywh = np.stack([(u_min + u_max) / 2.0, (v_min + v_max) / 2.0, u_max - u_min, v_max - v_min], axis=1)
    xywh[~in_front] = np.nan
    with np.errstate(invalid="ignore"):
        visible = in_front & camera.in_image(xywh[:, 0], xywh[:, 1]) & (xywh[:, 2] >= MIN_VISIBLE_WIDTH_PX)
    return xywh, visible


def observe_boxes(
    trajectory: Trajectory, camera: CameraModel, aircraft: AircraftType
) -> tuple[np.ndarray, np.ndarray]:
    """True boxes (N, 4) as x_px, y_px, w_px, h_px (see the module docstring) and visibility (N,) bool."""
    n = len(trajectory)
    if n == 0:
        return np.zeros((0, 4)), np.zeros(0, dtype=bool)
    centres, rotations = camera_poses(trajectory, camera)
    points = np.asarray(aircraft.box_points_body(), dtype=np.float64)
    enu = centres[:, None, :] + np.matmul(rotations, points.T).transpose(0, 2, 1)  # (N, K, 3) at the camera
    points_camera = enu @ camera.rotation.T
    u, v = lens_pixels(points_camera, camera)
    extremes = np.stack([np.argmin(u, axis=1), np.argmax(u, axis=1), np.argmin(v, axis=1), np.argmax(v, axis=1)], axis=1)
    chosen = enu[np.arange(n)[:, None], extremes]  # (N, 4, 3): the points at min u, max u, min v, max v
    pu, pv, _ = camera.enu_to_pixel(chosen[..., 0].ravel(), chosen[..., 1].ravel(), chosen[..., 2].ravel())
    pu, pv = pu.reshape(n, 4), pv.reshape(n, 4)
    in_front = np.all(points_camera[..., 2] > 0.0, axis=1)
    xywh = np.stack([(pu[:, 0] + pu[:, 1]) / 2.0, (pv[:, 2] + pv[:, 3]) / 2.0, pu[:, 1] - pu[:, 0], pv[:, 3] - pv[:, 2]], axis=1)
    xywh[~in_front] = np.nan
    with np.errstate(invalid="ignore"):
        visible = in_front & camera.in_image(xywh[:, 0], xywh[:, 1]) & (xywh[:, 2] >= MIN_VISIBLE_WIDTH_PX)
    return xywh, visible
