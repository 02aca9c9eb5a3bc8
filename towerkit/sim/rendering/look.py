"""What an aircraft looks like to the renderer: its mesh, paint per part, and its lights (body axes).

Paint is linear-RGB albedo per mesh part (white fuselage, grey wings, a dark livery fin, dark gear). Lights are the
ones a tower camera sees on final: two landing lights in the wing roots, shining forward in a ~12 deg beam, and the
red (left) and green (right) wing-tip navigation lights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PART_ALBEDO_RGB: dict[str, tuple[float, float, float]] = {
    "fuselage": (0.78, 0.78, 0.79),
    "wing": (0.52, 0.53, 0.55),
    "horizontal_tail": (0.62, 0.62, 0.64),
    "fin": (0.07, 0.10, 0.30),
    "engine": (0.60, 0.60, 0.62),
    "gear": (0.07, 0.07, 0.07),
}
DEFAULT_ALBEDO_RGB = (0.65, 0.65, 0.66)

# Strength of a light (scene radiance x pixels at 1 m range and fx = 5000 px), set so that the landing lights make a
# clear dot at 10 NM in twilight and a visible spot by day at 2 NM. Navigation lights are ~1/1000 of a landing
# light (~100 cd against ~100,000 cd on the beam axis), so they show only within a few NM in twilight.
LANDING_LIGHT_STRENGTH = 4.4e7
NAV_LIGHT_STRENGTH = 4.4e4
LANDING_BEAM_DEG = 12.0


@dataclass(frozen=True)
class AircraftLook:
    """Mesh (vertices (V, 3), faces (F, 3)) with albedo (F, 3), and lights: positions (K, 3), colours (K, 3),
    strengths (K,) and whether each is a forward beam (landing light) or omnidirectional. `outward` says whether the
    faces are consistently outward-oriented (then faces turned away from the camera can be culled)."""

    vertices: np.ndarray
    faces: np.ndarray
    albedo_rgb: np.ndarray
    light_positions: np.ndarray
    light_rgb: np.ndarray
    light_strength: np.ndarray
    light_beam: np.ndarray
    outward: bool


def _signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def aircraft_look(aircraft: object) -> AircraftLook:
    """The look of an aircraft type: anything with `.mesh() -> (vertices, faces)` and `span_m`, `length_m`
    (optionally `.mesh_face_parts()` indexing `towerkit.sim.flight.mesh.PART_NAMES`, for paint per part)."""
    vertices, faces = aircraft.mesh()  # type: ignore[attr-defined]
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    albedo = np.tile(np.asarray(DEFAULT_ALBEDO_RGB), (faces.shape[0], 1))
    parts_of = getattr(aircraft, "mesh_face_parts", None)
    if callable(parts_of):
        from towerkit.sim.flight.mesh import PART_NAMES

        parts = np.asarray(parts_of())
        for code, name in enumerate(PART_NAMES):
            albedo[parts == code] = PART_ALBEDO_RGB.get(name, DEFAULT_ALBEDO_RGB)
    span = float(getattr(aircraft, "span_m", np.ptp(vertices[:, 1])))
    length = float(getattr(aircraft, "length_m", np.ptp(vertices[:, 0])))
    z_low = float(np.percentile(vertices[:, 2], 60))
    tip_right = vertices[np.argmax(vertices[:, 1])]
    tip_left = vertices[np.argmin(vertices[:, 1])]
    positions = np.array([
        [0.06 * length, 0.09 * span, z_low], [0.06 * length, -0.09 * span, z_low], tip_left, tip_right,
    ])
    colours = np.array([[1.0, 0.95, 0.85], [1.0, 0.95, 0.85], [1.0, 0.1, 0.05], [0.1, 1.0, 0.3]])
    strength = np.array([LANDING_LIGHT_STRENGTH] * 2 + [NAV_LIGHT_STRENGTH] * 2)
    beam = np.array([True, True, False, False])
    arrays = (vertices, faces, albedo, positions, colours, strength, beam)
    for array in arrays:
        array.setflags(write=False)
    return AircraftLook(*arrays, outward=_signed_volume(vertices, faces) > 0.0)


def light_flux_rgb(
    look: AircraftLook,
    forward_enu: np.ndarray,
    light_enu: np.ndarray,
    transmittance: float,
    focal_px: float,
) -> np.ndarray:
    """Flux (K, 3) of each light reaching the camera at the ENU origin (scene radiance x pixels).

    Inverse-square in range, attenuated by the air, scaled by the focal length squared (a longer lens spreads the
    same sky over more pixels, not the point light), landing lights weighted by a Gaussian beam around `forward_enu`.
    """
    to_camera = -np.asarray(light_enu, dtype=np.float64)
    distance = np.linalg.norm(to_camera, axis=1)
    cos_off = (to_camera @ np.asarray(forward_enu)) / np.maximum(distance, 1e-9)
    off_axis_deg = np.degrees(np.arccos(np.clip(cos_off, -1.0, 1.0)))
    beam = np.where(look.light_beam, np.exp(-((off_axis_deg / LANDING_BEAM_DEG) ** 2)), 1.0)
    strength = look.light_strength * beam * transmittance * (focal_px / 5000.0) ** 2 / np.maximum(distance, 1.0) ** 2
    return strength[:, None] * look.light_rgb
