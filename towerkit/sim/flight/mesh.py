"""A parametric airliner mesh in body axes (x forward, y right, z down; metres; origin near the centre of gravity).

Why a mesh and not a handful of points: the renderer draws it, and the bounding box of the projected mesh vertices is
then exactly the box of the drawn silhouette (perspective maps triangles to triangles), so boxes.csv and rendered
video agree. The shape is built from a few real dimensions (span, length, overall height, fuselage width/height,
wing area and sweep, engine count) and fixed airliner proportions (documented below); it is meant to be recognisable
at 5-200 px, not an engineering model.

Layout (fractions of the length L, measured from the nose, and of the span b):
- fuselage: elliptical cross-section fuselage_width x fuselage_height; ellipsoidal nose over the first 10 %,
  constant section to 70 %, an upswept tail cone to the end (the top stays level, the bottom rises); origin at 47 %.
- wing: trapezoid of the published reference area with taper 0.25, the published quarter-chord sweep, 5.5 deg
  dihedral, low-mounted; the mean aerodynamic chord's quarter point is at the origin; thickness 13 % (root) to 10 %.
- horizontal tail: span 0.36 b, area 0.24 of the wing, taper 0.3, sweep of the wing + 6 deg, 7 deg dihedral,
  its tip trailing edges at 99.5 % of L.
- vertical fin: root chord 0.14 L on the aft fuselage top, taper 0.35, sweep of the wing + 12 deg, its tip
  trailing edge at 99 % of L; its top is at the published overall height above the wheels.
- engines: nacelles under the wing, diameter 0.058 b (two engines, at 32 % of the half-span) or 0.044 b (four, at
  38 % and 66 %), length 1.8 diameters, 55 % of it ahead of the leading edge.
- landing gear (down, as on final approach): a nose leg and two main legs (track 0.17 b), wheels down to
  `belly_clearance_m` below the fuselage bottom, so that wheel bottom to fin top is the overall height.

Every part is a closed, consistently outward-oriented triangle surface (the tests check each edge is shared by exactly
two faces in opposite directions); parts may intersect each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PART_NAMES: tuple[str, ...] = ("fuselage", "wing", "horizontal_tail", "fin", "engine", "gear")
FUSELAGE_SEGMENTS = 16
NACELLE_SEGMENTS = 12
CG_FRACTION = 0.47


@dataclass(frozen=True)
class Airframe:
    """The dimensions a mesh is built from (metres, degrees)."""

    span_m: float
    length_m: float
    height_m: float
    fuselage_width_m: float
    fuselage_height_m: float
    wing_area_m2: float
    wing_sweep_deg: float
    n_engines: int
    belly_clearance_m: float


@dataclass(frozen=True)
class Mesh:
    """Vertices (V, 3) float64, faces (F, 3) int32, a part code per face (F,) int8 (index into PART_NAMES) and
    named key points (each a vertex of the mesh). Arrays are read-only."""

    vertices: np.ndarray
    faces: np.ndarray
    face_parts: np.ndarray
    key_points: dict[str, np.ndarray] = field(default_factory=dict)


class _Builder:
    """Accumulates closed parts; each part is re-oriented so that its faces point outwards."""

    def __init__(self) -> None:
        self.vertices: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.parts: list[np.ndarray] = []
        self.count = 0

    def add_part(self, points: np.ndarray, faces: np.ndarray, part: str) -> int:
        """Add a closed surface; returns the index of its first vertex in the whole mesh."""
        points = np.asarray(points, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if _signed_volume(points, faces) < 0.0:
            faces = faces[:, ::-1]
        offset = self.count
        self.vertices.append(points)
        self.faces.append(faces + offset)
        self.parts.append(np.full(len(faces), PART_NAMES.index(part), dtype=np.int8))
        self.count += len(points)
        return offset

    def build(self, key_points: dict[str, np.ndarray]) -> Mesh:
        vertices = np.concatenate(self.vertices)
        faces = np.concatenate(self.faces).astype(np.int32)
        parts = np.concatenate(self.parts)
        keys = {name: np.array(point, dtype=np.float64) for name, point in key_points.items()}
        for array in (vertices, faces, parts, *keys.values()):
            array.setflags(write=False)
        return Mesh(vertices, faces, parts, keys)


def _signed_volume(points: np.ndarray, faces: np.ndarray) -> float:
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def loft(sections: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface through rings of M points (or single-point apexes at either end).

    Ring ends that are not apexes are closed by a fan around their centroid (an added vertex).
    Returns (points (P, 3), faces (F, 3)); orientation is fixed later by the builder.
    """
    rings = [np.atleast_2d(np.asarray(s, dtype=np.float64)) for s in sections]
    m = max(len(r) for r in rings)
    points: list[np.ndarray] = []
    starts: list[int] = []
    n = 0
    for ring in rings:
        starts.append(n)
        points.append(ring)
        n += len(ring)
    faces: list[tuple[int, int, int]] = []
    for i in range(len(rings) - 1):
        a, b = starts[i], starts[i + 1]
        na, nb = len(rings[i]), len(rings[i + 1])
        for j in range(m):
            k = (j + 1) % m
            if na == 1:
                faces.append((a, b + k, b + j))
            elif nb == 1:
                faces.append((a + j, a + k, b))
            else:
                faces.append((a + j, a + k, b + k))
                faces.append((a + j, b + k, b + j))
    for index, ring in ((0, rings[0]), (len(rings) - 1, rings[-1])):
        if len(ring) == 1:
            continue
        centre = n
        points.append(ring.mean(axis=0, keepdims=True))
        n += 1
        s = starts[index]
        for j in range(m):
            k = (j + 1) % m
            # Edges run opposite to the neighbouring side faces, so the surface is consistently oriented.
            faces.append((centre, s + k, s + j) if index == 0 else (centre, s + j, s + k))
    return np.concatenate(points), np.asarray(faces, dtype=np.int64)


def box(centre: tuple[float, float, float], size: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box as a loft of two square rings."""
    cx, cy, cz = centre
    dx, dy, dz = (s / 2.0 for s in size)
    square = np.array([[-dy, -dz], [dy, -dz], [dy, dz], [-dy, dz]])
    rings = [np.column_stack([np.full(4, cx + sx), cy + square[:, 0], cz + square[:, 1]]) for sx in (dx, -dx)]
    return loft(rings)


def _ellipse(x: float, half_width: float, half_height: float, z_centre: float, segments: int, y_centre: float = 0.0) -> np.ndarray:
    theta = 2.0 * np.pi * np.arange(segments) / segments
    return np.column_stack([np.full(segments, x), y_centre + half_width * np.cos(theta), z_centre + half_height * np.sin(theta)])


def _fuselage_profile(u: float) -> tuple[float, float]:
    """(radius factor, centreline z in half-heights: negative is up) at fraction u of the length from the nose."""
    if u <= 0.10:
        r = math.sqrt(max(0.0, 1.0 - (1.0 - u / 0.10) ** 2))
        return r, 0.15 * (1.0 - r)  # the nose droops slightly
    if u <= 0.70:
        return 1.0, 0.0
    t = (u - 0.70) / 0.30
    r = 1.0 - 0.88 * t**1.3
    return r, -(1.0 - r) * 0.92  # the top stays nearly level, the bottom sweeps up


FUSELAGE_STATIONS = (0.0, 0.01, 0.025, 0.05, 0.075, 0.10, 0.30, CG_FRACTION, 0.70, 0.78, 0.86, 0.93, 1.0)


def _wing_section(x_le: float, y: float, z: float, chord: float, thickness: float) -> np.ndarray:
    """Diamond section in the x-z plane: leading edge, top, trailing edge, bottom."""
    return np.array(
        [[x_le, y, z], [x_le - 0.35 * chord, y, z - thickness / 2], [x_le - chord, y, z], [x_le - 0.35 * chord, y, z + thickness / 2]]
    )


def _fin_section(x_le: float, z: float, chord: float, thickness: float) -> np.ndarray:
    """Diamond section in the x-y plane (a horizontal cut through the fin)."""
    return np.array([[x_le, 0.0, z], [x_le - 0.35 * chord, thickness / 2, z], [x_le - chord, 0.0, z], [x_le - 0.35 * chord, -thickness / 2, z]])


@dataclass(frozen=True)
class _Surface:
    """A tapered, swept lifting surface from its centreline (root) chord, span, taper and leading-edge sweep."""

    root_chord: float
    semi_span: float
    taper: float
    le_sweep_rad: float
    x_le_root: float

    def chord(self, y: float) -> float:
        return self.root_chord * (1.0 - (1.0 - self.taper) * y / self.semi_span)

    def x_le(self, y: float) -> float:
        return self.x_le_root - y * math.tan(self.le_sweep_rad)


def _le_sweep(quarter_chord_sweep_deg: float, root: float, tip: float, semi_span: float) -> float:
    return math.atan(math.tan(math.radians(quarter_chord_sweep_deg)) + (root - tip) / (4.0 * semi_span))


def build_mesh(a: Airframe) -> Mesh:
    """The mesh of one airframe (see the module docstring for the proportions)."""
    L, b = a.length_m, a.span_m
    hw, hh = a.fuselage_width_m / 2.0, a.fuselage_height_m / 2.0
    x_nose = CG_FRACTION * L
    builder = _Builder()
    keys: dict[str, np.ndarray] = {}

    def x_at(u: float) -> float:
        return x_nose - u * L

    def fuselage_top_z(u: float) -> float:
        r, zc = _fuselage_profile(u)
        return zc * hh - r * hh

    # Fuselage.
    rings = []
    for u in FUSELAGE_STATIONS:
        r, zc = _fuselage_profile(u)
        if r <= 0.0:
            rings.append(np.array([[x_at(u), 0.0, zc * hh]]))
        elif u == 1.0:
            rings.append(np.array([[x_at(u), 0.0, zc * hh]]))
        else:
            rings.append(_ellipse(x_at(u), r * hw, r * hh, zc * hh, FUSELAGE_SEGMENTS))
    points, faces = loft(rings)
    builder.add_part(points, faces, "fuselage")
    keys["nose"] = rings[0][0]
    keys["tail_cone"] = rings[-1][0]
    cg_ring = rings[FUSELAGE_STATIONS.index(CG_FRACTION)]
    keys["fuselage_bottom"] = cg_ring[FUSELAGE_SEGMENTS // 4]
    keys["fuselage_top"] = cg_ring[3 * FUSELAGE_SEGMENTS // 4]

    # Wing: reference trapezoid (centreline chord c0, taper 0.25), MAC quarter point at the origin.
    taper, semi = 0.25, b / 2.0
    c0 = 2.0 * a.wing_area_m2 / (b * (1.0 + taper))
    le_sweep = _le_sweep(a.wing_sweep_deg, c0, c0 * taper, semi)
    y_mac = (b / 6.0) * (1.0 + 2.0 * taper) / (1.0 + taper)
    mac = (2.0 / 3.0) * c0 * (1.0 + taper + taper**2) / (1.0 + taper)
    wing = _Surface(c0, semi, taper, le_sweep, mac / 4.0 + y_mac * math.tan(le_sweep))
    z_wing_root = 0.55 * hh
    dihedral = math.radians(5.5)

    def wing_z(y: float) -> float:
        return z_wing_root - y * math.tan(dihedral)

    y_root = 0.8 * hw
    for side, sign in (("right", 1.0), ("left", -1.0)):
        sections = [
            _wing_section(wing.x_le(y), sign * y, wing_z(y), wing.chord(y), thickness * wing.chord(y))
            for y, thickness in ((y_root, 0.13), (semi, 0.10))
        ]
        points, faces = loft(sections)
        builder.add_part(points, faces, "wing")
        keys[f"{side}_wing_tip"] = sections[1][0]

    # Horizontal tail.
    span_h = 0.36 * b
    semi_h, taper_h = span_h / 2.0, 0.3
    c0_h = 2.0 * 0.24 * a.wing_area_m2 / (span_h * (1.0 + taper_h))
    le_sweep_h = _le_sweep(a.wing_sweep_deg + 6.0, c0_h, c0_h * taper_h, semi_h)
    tail = _Surface(c0_h, semi_h, taper_h, le_sweep_h, x_at(0.995) + taper_h * c0_h + semi_h * math.tan(le_sweep_h))
    u_tail = (x_nose - tail.x_le_root + 0.5 * c0_h) / L
    z_tail = _fuselage_profile(min(u_tail, 1.0))[1] * hh
    for sign in (1.0, -1.0):
        sections = [
            _wing_section(tail.x_le(y), sign * y, z_tail - y * math.tan(math.radians(7.0)), tail.chord(y), 0.10 * tail.chord(y))
            for y in (0.0, semi_h)
        ]
        points, faces = loft(sections)
        builder.add_part(points, faces, "horizontal_tail")

    # Vertical fin: top at the overall height above the wheels.
    z_ground = hh + a.belly_clearance_m
    z_top = z_ground - a.height_m
    c_root_v, taper_v = 0.14 * L, 0.35
    sweep_v = math.radians(a.wing_sweep_deg + 12.0)
    # The fin's height sets how far its swept root sits ahead of the tip: estimate the root's height on the fuselage
    # at 80 % of the length, place the root, then sit it on the fuselage top at its mid-chord station.
    z_root = fuselage_top_z(0.80) + 0.15 * hh
    fin_height = max(z_root - z_top, 0.1 * hh)
    x_le_tip = x_at(0.99) + taper_v * c_root_v
    x_le_root = min(x_le_tip + fin_height * math.tan(sweep_v), x_at(0.70))
    u_root = (x_nose - x_le_root + 0.5 * c_root_v) / L
    z_root = fuselage_top_z(min(u_root, 1.0)) + 0.15 * hh
    sections = [
        _fin_section(x_le_root, z_root, c_root_v, 0.11 * c_root_v),
        _fin_section(x_le_tip, z_top, taper_v * c_root_v, 0.11 * taper_v * c_root_v),
    ]
    points, faces = loft(sections)
    builder.add_part(points, faces, "fin")
    keys["fin_top"] = sections[1][0]

    # Engines under the wing, numbered from left to right.
    if a.n_engines >= 4:
        diameter, stations = 0.044 * b, (-0.66, -0.38, 0.38, 0.66)
    else:
        diameter, stations = 0.058 * b, (-0.32, 0.32)
    nacelle_length = 1.8 * diameter
    profile = ((0.0, 0.45), (0.15, 0.50), (0.60, 0.48), (1.0, 0.30))
    for number, eta in enumerate(stations, start=1):
        y = eta * semi
        x_front = wing.x_le(abs(y)) + 0.55 * nacelle_length
        z_axis = wing_z(abs(y)) + 0.55 * diameter
        rings = [_ellipse(x_front - s * nacelle_length, r * diameter, r * diameter, z_axis, NACELLE_SEGMENTS, y) for s, r in profile]
        points, faces = loft(rings)
        builder.add_part(points, faces, "engine")
        keys[f"engine_{number}"] = points[-2]  # the centroid of the inlet cap (the first closed ring)

    # Landing gear, down.
    wheel = 0.27 * a.fuselage_height_m
    leg = 0.07 * a.fuselage_height_m
    x_nose_gear = x_at(0.11)
    top = hh * 0.8
    gear = [
        ((x_nose_gear, 0.0), 0.8 * wheel, 0.5 * wheel, _fuselage_profile(0.11)[1] * hh + top),
        ((-0.06 * L, 0.085 * b), wheel, 0.7 * wheel, wing_z(0.085 * b)),
        ((-0.06 * L, -0.085 * b), wheel, 0.7 * wheel, wing_z(0.085 * b)),
    ]
    for (gx, gy), wheel_length, wheel_width, z_attach in gear:
        wheel_top = z_ground - wheel_length
        leg_length = max(wheel_top - z_attach, 0.05)
        for centre, size in (
            ((gx, gy, z_attach + leg_length / 2.0), (leg, leg, leg_length)),
            ((gx, gy, z_ground - wheel_length / 2.0), (wheel_length, wheel_width, wheel_length)),
        ):
            points, faces = box(centre, size)
            builder.add_part(points, faces, "gear")
    return builder.build(keys)


def convex_hull_indices(vertices: np.ndarray) -> np.ndarray:
    """Indices of the vertices on the convex hull (scipy's Qhull), sorted.

    The tight box of projected points is reached at hull vertices (in front of the camera, a perspective projection
    maps the hull to the hull of the images), so boxes from these few points equal boxes from all vertices.
    """
    from scipy.spatial import ConvexHull

    return np.sort(ConvexHull(np.asarray(vertices, dtype=np.float64)).vertices).astype(np.int64)
