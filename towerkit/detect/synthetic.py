"""Synthetic sky frames with tiny anti-aliased aircraft, for testing and tuning detectors without the renderer.

A frame is a vertical sky gradient above a horizon line, textured ground with small bright and dark clutter
(lights, buildings) below it, Gaussian sensor noise, and
aircraft drawn as a head-on silhouette (wing, fuselage, fin, engines) by 8x supersampling, so edge pixels carry
partial coverage like a real camera's. The tight true box of each silhouette comes back with the frame, in the
docs/CONVENTIONS.md box convention (centre, size; pixel (0, 0) is the centre of the top-left pixel).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["SyntheticAircraft", "aircraft_coverage", "sky_frame"]

_SS = 8  # supersampling factor


@dataclass(frozen=True)
class SyntheticAircraft:
    """One aircraft: centre of its tight box (px), wing span (px), grey level it is drawn in (0..255)."""

    x_px: float
    y_px: float
    span_px: float
    level: float = 40.0


def _silhouette(span: float) -> list[np.ndarray]:
    """Polygons (px, relative to the wing centre) of a head-on airliner of the given span: wings slightly
    dihedral, round fuselage, fin on top, two engines below the wings (B737-like proportions)."""
    s = span / 2
    t = max(0.045 * span, 0.35)  # wing thickness
    wing = np.array([[-s, -0.06 * s], [0, 0.02 * s], [s, -0.06 * s], [s, -0.06 * s + t], [0, 0.02 * s + t],
                     [-s, -0.06 * s + t]])
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    r = 0.11 * s
    fuselage = np.column_stack([r * np.cos(angles), r * np.sin(angles)])
    fin = np.array([[-0.02 * s, -0.9 * r], [-0.015 * s, -0.62 * s], [0.015 * s, -0.62 * s], [0.02 * s, -0.9 * r]])
    polys = [wing, fuselage, fin]
    re = 0.07 * s
    for cx in (-0.33 * s, 0.33 * s):
        polys.append(np.column_stack([cx + re * np.cos(angles), 0.12 * s + re * np.sin(angles)]))
    return polys


def aircraft_coverage(span_px: float) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Coverage map (h, w) float32 in [0, 1] of one silhouette, and its tight box (x, y, w, h) in the map's
    pixels (pixel centres at integers)."""
    import cv2

    polys = _silhouette(span_px)
    pts = np.concatenate(polys)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    offset = -lo + 2.0  # two pixels of margin around the shape
    size = np.ceil(hi - lo + 4.0).astype(int)
    canvas = np.zeros((size[1] * _SS, size[0] * _SS), dtype=np.uint8)
    shift = 4  # cv2 fixed-point bits
    for poly in polys:
        # map px coordinates (pixel centres at integers) to the supersampled grid, whose cells span [j, j + 1)
        fine = ((poly + offset + 0.5) * _SS - 0.5) * (1 << shift)
        cv2.fillPoly(canvas, [np.round(fine).astype(np.int32)], 255, lineType=cv2.LINE_8, shift=shift)
    coverage = canvas.reshape(size[1], _SS, size[0], _SS).mean(axis=(1, 3)).astype(np.float32) / 255.0
    box_lo, box_hi = lo + offset, hi + offset
    return coverage, ((box_lo[0] + box_hi[0]) / 2, (box_lo[1] + box_hi[1]) / 2, *(box_hi - box_lo))


def sky_frame(width_px: int = 1920, height_px: int = 1080, aircraft: Sequence[SyntheticAircraft] = (),
              horizon_row: float | None = 760.0, sky_top: float = 150.0, sky_bottom: float = 215.0,
              noise_sigma: float = 2.0, seed: int = 0, ground_clutter: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """A BGR uint8 frame and the true boxes (N, 4) of `aircraft` (tight box of each silhouette).

    Each aircraft is placed with the centre of its tight box at (x_px, y_px) to within 1/8 px."""
    import cv2

    rng = np.random.default_rng(seed)
    rows = np.arange(height_px, dtype=np.float32)[:, None]
    horizon = height_px if horizon_row is None else horizon_row
    sky = sky_top + (sky_bottom - sky_top) * np.clip(rows / max(horizon, 1.0), 0, 1)
    gray = np.broadcast_to(sky, (height_px, width_px)).astype(np.float32).copy()
    if horizon_row is not None:
        ground_rows = slice(int(np.ceil(horizon_row)), height_px)
        texture = cv2.GaussianBlur(rng.normal(0, 25, size=gray[ground_rows].shape).astype(np.float32), (0, 0), 2.5)
        gray[ground_rows] = 95.0 + texture
        for _ in range(ground_clutter):  # lights and buildings: what a small-target detector trips over
            x, y = int(rng.integers(0, width_px - 6)), int(rng.integers(ground_rows.start + 4, height_px - 4))
            w, h = int(rng.integers(2, 6)), int(rng.integers(1, 4))
            gray[y:y + h, x:x + w] = rng.choice([20.0, 240.0])
    boxes = []
    for plane in aircraft:
        coverage, (bx, by, bw, bh) = aircraft_coverage(plane.span_px)
        # integer placement plus a sub-pixel shift of the coverage map (bilinear) to hit (x_px, y_px)
        ix, iy = int(np.floor(plane.x_px - bx)), int(np.floor(plane.y_px - by))
        fx, fy = plane.x_px - bx - ix, plane.y_px - by - iy
        m = np.float32([[1, 0, fx], [0, 1, fy]])
        h, w = coverage.shape
        shifted = cv2.warpAffine(coverage, m, (w + 1, h + 1), flags=cv2.INTER_LINEAR)
        y0, x0 = max(iy, 0), max(ix, 0)
        y1, x1 = min(iy + h + 1, height_px), min(ix + w + 1, width_px)
        if y1 <= y0 or x1 <= x0:
            continue
        c = shifted[y0 - iy:y1 - iy, x0 - ix:x1 - ix]
        gray[y0:y1, x0:x1] = gray[y0:y1, x0:x1] * (1 - c) + plane.level * c
        boxes.append((plane.x_px, plane.y_px, bw, bh))
    gray += rng.normal(0, noise_sigma, size=gray.shape).astype(np.float32)
    frame = cv2.cvtColor(np.clip(np.round(gray), 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    return frame, np.array(boxes, dtype=np.float64).reshape(-1, 4)
