"""Aircraft attitude as rotations: body axes -> ENU at the aircraft -> ENU at a camera (docs/CONVENTIONS.md sections 3, 5).

Body axes are x forward, y right, z down. Attitude is the aerospace 3-2-1 sequence: heading (where the nose points:
the ground track plus the crab angle in a crosswind; the argument keeps its historical name track_deg) from true
north clockwise, then pitch (nose up positive), then bank (right wing down positive, which is a right turn). Every function takes scalars or equal-length arrays; arrays of N samples give (N, 3, 3) stacks.

Directions move between the ENU frames of two places by the exact rotation through ECEF (no flat-earth shortcut): the
result equals `towerkit.geo.enu_to_enu_rotation`, sample by sample, and the tests hold that.
"""

from __future__ import annotations

import numpy as np

from towerkit.geo import ecef_to_enu_rotation

ArrayLike = np.ndarray | float


def body_to_enu_rotation(track_deg: ArrayLike, pitch_deg: ArrayLike, bank_deg: ArrayLike) -> np.ndarray:
    """Rotation (3, 3), or (N, 3, 3) for arrays, taking body-axis vectors to ENU at the aircraft.

    Its columns are the body x (forward), y (right wing) and z (down) axes expressed in east, north, up.
    """
    psi, theta, phi = (np.radians(np.asarray(v, dtype=np.float64)) for v in (track_deg, pitch_deg, bank_deg))
    psi, theta, phi = np.broadcast_arrays(psi, theta, phi)
    cp, sp = np.cos(psi), np.sin(psi)
    ct, st = np.cos(theta), np.sin(theta)
    cf, sf = np.cos(phi), np.sin(phi)
    # Body -> NED is Rz(psi) Ry(theta) Rx(phi); ENU rows are NED's (east, north, -down).
    north = np.stack([ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp], axis=-1)
    east = np.stack([ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp], axis=-1)
    up = -np.stack([-st, sf * ct, cf * ct], axis=-1)
    return np.stack([east, north, up], axis=-2)


def ecef_to_enu_rotations(lat_deg: ArrayLike, lon_deg: ArrayLike) -> np.ndarray:
    """Vectorised `towerkit.geo.ecef_to_enu_rotation`: (N, 3, 3) (or (3, 3)) with rows e, n, u in ECEF."""
    lat, lon = np.broadcast_arrays(np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float)))
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    zero = np.zeros_like(lat)
    east = np.stack([-so, co, zero], axis=-1)
    north = np.stack([-sl * co, -sl * so, cl], axis=-1)
    up = np.stack([cl * co, cl * so, sl], axis=-1)
    return np.stack([east, north, up], axis=-2)


def enu_to_enu_rotations(lat_deg: ArrayLike, lon_deg: ArrayLike, target: tuple[float, float, float]) -> np.ndarray:
    """Rotations of direction vectors from ENU at each (lat, lon) to ENU at `target` = (lat, lon, h): (N, 3, 3)."""
    target_rotation = ecef_to_enu_rotation(float(target[0]), float(target[1]))
    source = ecef_to_enu_rotations(lat_deg, lon_deg)
    return target_rotation @ np.swapaxes(source, -1, -2)


def body_to_target_enu_rotation(
    track_deg: ArrayLike,
    pitch_deg: ArrayLike,
    bank_deg: ArrayLike,
    lat_deg: ArrayLike,
    lon_deg: ArrayLike,
    target: tuple[float, float, float],
) -> np.ndarray:
    """Body axes of aircraft at (lat, lon) -> ENU at `target` (a camera): (N, 3, 3) or (3, 3)."""
    return enu_to_enu_rotations(lat_deg, lon_deg, target) @ body_to_enu_rotation(track_deg, pitch_deg, bank_deg)
