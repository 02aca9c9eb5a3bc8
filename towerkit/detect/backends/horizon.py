"""Where the sky ends: the horizon row per column band, from the vertical brightness step sky -> ground.

Aircraft on final are always above the horizon as a tower camera sees it, while the ground (runway lights,
buildings, texture) is where a small-target detector finds its false alarms; so the contrast detector looks only
above the horizon. Per band of `band_px` columns the band-mean profile is smoothed and the row of the strongest
vertical step is a candidate; a robust line through the candidates (Theil-Sen slope, median intercept, then a
least-squares refit on the inliers) rejects the band an aircraft or a cloud edge fooled. Trailing all-black rows
(tiling's padding) are ignored. No step strong enough in most bands means no horizon: the image is all sky.
"""

from __future__ import annotations

import numpy as np

__all__ = ["content_height", "estimate_horizon", "horizon_rows"]


def _fit_line(xs: np.ndarray, ys: np.ndarray, inlier_px: float) -> tuple[float, float, np.ndarray]:
    """Robust line y = a + b x: Theil-Sen, then least squares on points within inlier_px of it."""
    i, j = np.triu_indices(len(xs), k=1)
    slope = float(np.median((ys[j] - ys[i]) / (xs[j] - xs[i]))) if len(xs) > 1 else 0.0
    intercept = float(np.median(ys - slope * xs))
    inliers = np.abs(ys - (intercept + slope * xs)) <= inlier_px
    if inliers.sum() >= 2:
        slope, intercept = (float(v) for v in np.polyfit(xs[inliers], ys[inliers], 1))
        inliers = np.abs(ys - (intercept + slope * xs)) <= inlier_px
    return intercept, slope, inliers


def content_height(gray: np.ndarray) -> int:
    """Rows of `gray` above its trailing all-black rows (tiling pads frames with black at the bottom)."""
    if gray.shape[0] == 0 or gray[-1].any():
        return int(gray.shape[0])
    row_max = gray.max(axis=1)
    return int(gray.shape[0] - np.argmax(row_max[::-1] > 0)) if row_max.any() else 0


def estimate_horizon(gray: np.ndarray, band_px: int = 64, min_step: float = 8.0, smooth_px: float = 3.0,
                     inlier_px: float = 6.0) -> tuple[float, float] | None:
    """(intercept, slope) of the horizon line row = intercept + slope * column in `gray` (H, W) uint8 pixels, or
    None when no horizon is in view. `min_step`: smallest band-mean change (grey levels across 2 * smooth_px
    rows) that counts as sky -> ground."""
    import cv2

    h, w = gray.shape
    valid = content_height(gray)
    if valid < 8:
        return None
    bands = max(1, w // band_px)
    means = cv2.resize(gray[:valid, :bands * band_px], (bands, valid), interpolation=cv2.INTER_AREA)
    means = cv2.GaussianBlur(means.astype(np.float32), (1, 0), sigmaX=0.1, sigmaY=smooth_px)
    lag = max(1, int(round(2 * smooth_px)))
    if valid <= 2 * lag:
        return None
    step = np.abs(means[2 * lag:] - means[:-2 * lag])  # change across rows k .. k + 2 lag, centred at k + lag
    strongest = step.argmax(axis=0)
    strength = step[strongest, np.arange(bands)]
    found = strength >= min_step
    if found.sum() < max(1, bands // 2):
        return None
    xs = (np.arange(bands) + 0.5) * band_px - 0.5
    ys = strongest.astype(np.float64) + lag
    intercept, slope, inliers = _fit_line(xs[found], ys[found], inlier_px)
    if inliers.sum() < max(1, found.sum() // 2):
        return None
    return intercept, slope


def horizon_rows(line: tuple[float, float] | None, width_px: int, band_px: int, height_px: int) -> np.ndarray:
    """First ground row (exclusive end of sky) for each band of `band_px` columns, int (bands,); height_px when
    there is no horizon."""
    bands = -(-width_px // band_px)
    if line is None:
        return np.full(bands, height_px, dtype=np.int64)
    intercept, slope = line
    lo = np.arange(bands) * band_px
    hi = np.minimum(lo + band_px, width_px) - 1
    top = np.minimum(intercept + slope * lo, intercept + slope * hi)  # the higher end of the line in each band
    return np.clip(np.floor(top), 0, height_px).astype(np.int64)
