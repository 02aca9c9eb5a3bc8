"""Helpers shared by the simulator tests (tests/test_sim_*.py): descriptors, small cameras, the independent box path."""

from __future__ import annotations

import numpy as np

from towerkit.camera import CameraModel
from towerkit.descriptors import Airport, Camera
from towerkit.geo import enu_to_geodetic
from towerkit.sim.flight.trajectory import ApproachConfig

#: The nominal intercept of the first simulator: no flight-technical error, no wind, the type's default approach
#: speed (tests of the guidance geometry itself; docs/DATASET.md "Approaches as flown" for the defaults).
CALM_INTERCEPT = dict(
    family="intercept", lateral_fte_m=(0.0, 0.0), vertical_fte_m=(0.0, 0.0), lateral_fte_floor_m=0.0,
    vertical_fte_floor_m=0.0, headwind_kt=(0.0, 0.0), crosswind_kt=(0.0, 0.0), approach_speed_model="type_default",
)


def calm_intercept(**updates: object) -> ApproachConfig:
    """ApproachConfig of CALM_INTERCEPT with `updates`."""
    return ApproachConfig(**{**CALM_INTERCEPT, **updates})


def small_camera(camera: Camera, scale: float = 0.125, **updates: object) -> Camera:
    """The same pose with a smaller image and focal length (same field of view), for fast renders."""
    k = camera.intrinsics
    intrinsics = k.model_copy(update={
        "width_px": int(round(k.width_px * scale)), "height_px": int(round(k.height_px * scale)),
        "fx_px": k.fx_px * scale, "fy_px": k.fy_px * scale,
        "cx_px": (round(k.width_px * scale) - 1) / 2.0, "cy_px": (round(k.height_px * scale) - 1) / 2.0,
    })
    return camera.model_copy(update={"intrinsics": intrinsics, **updates})


def independent_boxes(
    lat: np.ndarray, lon: np.ndarray, h_ell: np.ndarray, track: np.ndarray, pitch: np.ndarray, bank: np.ndarray,
    points_body: np.ndarray, camera: CameraModel,
) -> np.ndarray:
    """Boxes by another route than towerkit.sim.observation.observe: every shape point of every sample is turned into WGS84
    through pyproj (ENU at the aircraft -> geodetic), then projected with CameraModel.geodetic_to_pixel (pyproj ENU at
    the camera + cv2.projectPoints). The body -> ENU rotation is written out here from the 3-2-1 Euler definition."""
    boxes = np.empty((len(lat), 4))
    for i in range(len(lat)):
        psi, theta, phi = np.radians([track[i], pitch[i], bank[i]])
        rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
        ry = np.array([[np.cos(theta), 0, np.sin(theta)], [0, 1, 0], [-np.sin(theta), 0, np.cos(theta)]])
        rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
        ned = points_body @ (rz @ ry @ rx).T
        east, north, up = ned[:, 1], ned[:, 0], -ned[:, 2]
        plat, plon, ph = enu_to_geodetic(east, north, up, (float(lat[i]), float(lon[i]), float(h_ell[i])))
        u, v, z = camera.geodetic_to_pixel(plat, plon, ph)
        assert np.all(z > 0)
        boxes[i] = [(u.min() + u.max()) / 2, (v.min() + v.max()) / 2, u.max() - u.min(), v.max() - v.min()]
    return boxes


def without_fixes(airport: Airport, designator: str) -> Airport:
    """The airport with one runway end's approach fixes removed (the default-intercept path)."""
    runways = tuple(r.model_copy(update={"approach": ()}) if r.designator == designator else r for r in airport.runways)
    return airport.model_copy(update={"runways": runways})
