"""`contrast`: a classical small-target detector for aircraft against the sky (no model, no training).

Pipeline per image (a whole frame or a 640-px tile):
1. grey, then a small box filter, wider than tall by default (5 x 1): a distant airliner seen head-on is mostly
   a 1-px line of wing, so averaging along it lifts its contrast over the sensor noise ~2x;
2. black-hat and top-hat with a `kernel_px` square: the local contrast of anything thinner than the kernel
   (an airliner at 2-10 NM is a few px of wing, fuselage and fin), dark or bright;
3. sky mask: rows above the horizon (`horizon="auto"` estimates it, see `horizon.py`; or a row, or "none");
4. threshold adaptive to the image's noise: median response + `k_sigma` x the pixel noise sigma (robust, from
   the MAD of pixel differences) over the sky, never below `min_contrast` grey levels;
5. `cv2.findContours` on the (slightly dilated, to join wing and fuselage) binary image;
6. per blob, the box edges at half the local contrast plateau with linear interpolation between pixel centres:
   sub-pixel edges for anti-aliased shapes, hence centres well inside a pixel; score from contrast / noise;
   size filters.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.detect.detections import Detections
from towerkit.detect.protocol import DetectorInfo, check_frame

__all__ = ["ContrastDetector", "ContrastSettings", "create"]

VERSION = "1"


class ContrastSettings(BaseModel):
    """Every knob of the contrast detector (defaults tuned on rendered WSSS clips, see docs)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kernel_px: int = Field(15, ge=3)  # morphology square; larger than the thickest part of an aircraft
    smooth_px: tuple[int, int] = (5, 1)  # box filter (width, height) before the morphology; (1, 1) = none
    response_smooth_px: tuple[int, int] = (1, 1)  # box filter on the contrast response (polarity-free)
    polarity: Literal["both", "dark", "bright"] = "both"
    k_sigma: float = Field(7.0, gt=0)  # threshold = median response + k_sigma x pixel noise sigma
    min_contrast: float = Field(6.0, ge=0)  # grey levels; the threshold never goes below it
    merge_gap_px: int = Field(1, ge=0)  # blobs this close join (wing fragments)
    edge_fraction: float = Field(0.5, gt=0, lt=1)  # box edge where contrast falls to this part of its plateau
    min_area_px: int = Field(2, ge=1)  # pixels above threshold
    min_size_px: float = Field(2.0, ge=0)  # longer box side at least
    max_size_px: float = Field(400.0, gt=0)
    max_aspect: float = Field(12.0, gt=1)  # longer / shorter side at most (rejects wires, edges)
    horizon: Literal["auto", "none"] | int = "auto"  # "auto", "none" (all sky), or the first ground row
    horizon_margin_px: int = Field(8, ge=0)  # sky ends this far above the horizon (morphology sees past it)
    band_px: int = Field(64, ge=8)
    horizon_min_step: float = Field(8.0, gt=0)
    max_candidates: int = Field(64, ge=1)  # strongest blobs refined per image
    class_id: int = 4  # COCO airplane, the same id the YOLO backends report


class ContrastDetector:
    """Callable `frame -> Detections`; stateless, so one instance may serve several cameras."""

    def __init__(self, settings: ContrastSettings) -> None:
        import cv2

        self.settings = settings
        self.info = DetectorInfo(name="contrast", version=VERSION, input_size_px=None, wants_tiling=False)
        self._kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (settings.kernel_px, settings.kernel_px))
        gap = settings.merge_gap_px
        self._dilate = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * gap + 1, 2 * gap + 1)) if gap else None

    def __call__(self, frame: np.ndarray) -> Detections:
        import cv2

        s = self.settings
        check_frame(frame)
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        h, w = gray.shape
        sky_end = self._sky_rows(gray)  # first ground row per band
        rows = int(min(h, sky_end.max() + s.kernel_px))  # nothing below needs the morphology
        if sky_end.max() <= 0:
            return Detections.empty()
        g = gray[:rows]
        if s.smooth_px != (1, 1):
            g = cv2.blur(g, s.smooth_px)
        dark = cv2.morphologyEx(g, cv2.MORPH_BLACKHAT, self._kernel) if s.polarity != "bright" else None
        bright = cv2.morphologyEx(g, cv2.MORPH_TOPHAT, self._kernel) if s.polarity != "dark" else None
        response = dark if bright is None else bright if dark is None else cv2.max(dark, bright)
        if s.response_smooth_px != (1, 1):
            response = cv2.blur(response, s.response_smooth_px)
        sky = self._sky_mask(sky_end, rows, w)
        threshold, centre, spread = self._threshold(response, g, sky)
        _, binary = cv2.threshold(response, threshold, 255, cv2.THRESH_BINARY)
        binary &= sky
        if self._dilate is not None:
            binary = cv2.dilate(binary, self._dilate)
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return Detections.empty()
        rects = np.array([cv2.boundingRect(c) for c in contours], dtype=np.int64).reshape(-1, 4)
        return self._boxes(rects, response, threshold, centre, spread, sky_end)

    # stages -------------------------------------------------------------------------------------------------
    def _sky_rows(self, gray: np.ndarray) -> np.ndarray:
        from towerkit.detect.backends.horizon import estimate_horizon, horizon_rows

        s, (h, w) = self.settings, gray.shape
        if s.horizon == "none":
            line = None
        elif s.horizon == "auto":
            line = estimate_horizon(gray, s.band_px, s.horizon_min_step)
        else:
            line = (float(s.horizon), 0.0)
        return np.maximum(horizon_rows(line, w, s.band_px, h) - s.horizon_margin_px, 0)

    def _sky_mask(self, sky_end: np.ndarray, rows: int, width: int) -> np.ndarray:
        band = self.settings.band_px
        mask = np.zeros((rows, width), dtype=np.uint8)
        for i, end in enumerate(sky_end):
            mask[:end, i * band:(i + 1) * band] = 255
        return mask

    def _threshold(self, response: np.ndarray, image: np.ndarray, sky: np.ndarray) -> tuple[float, float, float]:
        """(threshold, median, robust spread) of the response over the sky, from every 4th row and column."""
        s = self.settings
        sample = response[::4, ::4][sky[::4, ::4] > 0]
        if sample.size < 64:
            return max(s.min_contrast, 1.0), 0.0, 1.0
        centre = float(np.median(sample))
        spread = max(1.4826 * float(np.median(np.abs(sample - centre))), 0.5)  # a flat sky has MAD 0
        return max(centre + s.k_sigma * spread, s.min_contrast), centre, spread

    def _boxes(self, rects: np.ndarray, response: np.ndarray, threshold: float, centre: float, spread: float,
               sky_end: np.ndarray) -> Detections:
        s = self.settings
        rows, width = response.shape
        peaks = [int(response[y:y + h, x:x + w].max()) for x, y, w, h in rects]
        # strongest candidates first (ties by position), at most max_candidates of them
        order = sorted(range(len(rects)), key=lambda i: (-peaks[i], tuple(rects[i])))[:s.max_candidates]
        out, scores = [], []
        for i in order:
            x, y, w, h = rects[i]
            pad = 2
            x0, y0 = max(x - pad, 0), max(y - pad, 0)
            x1, y1 = min(x + w + pad, width), min(y + h + pad, rows)
            patch = response[y0:y1, x0:x1].astype(np.float32) - centre
            core = patch > (threshold - centre)
            if core.sum() < s.min_area_px:
                continue
            box = _subpixel_box(patch, core, s.edge_fraction)
            if box is None:
                continue
            bx, by, bw, bh = box
            bx, by = bx + x0, by + y0
            longer, shorter = max(bw, bh), min(bw, bh)
            if longer < s.min_size_px or longer > s.max_size_px or longer > s.max_aspect * max(shorter, 0.5):
                continue
            band = min(max(int((bx + 0.5) // s.band_px), 0), len(sky_end) - 1)
            if by + bh / 2 > sky_end[band] + s.merge_gap_px:  # reaches into the ground
                continue
            snr = (peaks[i] - centre) / spread
            out.append((bx, by, bw, bh))
            scores.append(snr / (snr + s.k_sigma))
        if not out:
            return Detections.empty()
        return Detections(np.array(out), np.array(scores), np.full(len(out), s.class_id))


def _edge(profile: np.ndarray, first: int, direction: int, fraction: float) -> float:
    """Sub-pixel position (pixel-centre coordinates of `profile`) of the outer edge starting at index `first`
    (the outermost core pixel) going outwards in `direction` (-1 left/up, +1 right/down): where the profile falls
    to `fraction` of its local plateau (the max of the three pixels inside the edge), by linear interpolation."""
    n = len(profile)
    inner = [first - direction * k for k in range(3) if 0 <= first - direction * k < n]
    level = fraction * float(max(profile[k] for k in inner))
    i = first
    while profile[i] < level and 0 <= i - direction < n:  # a faint rim pixel: the crossing lies further in
        i -= direction
    while 0 <= i + direction < n and profile[i + direction] >= level:  # blur may spread the edge outwards
        i += direction
    if not 0 <= i + direction < n:
        return i + direction * 0.5
    inside, outside = float(profile[i]), float(profile[i + direction])
    t = (inside - level) / max(inside - outside, 1e-6)
    return i + direction * min(max(t, 0.0), 1.0)


def _subpixel_box(patch: np.ndarray, core: np.ndarray, fraction: float) -> tuple[float, float, float, float] | None:
    """(x, y, w, h) in patch pixels of the blob `core` (bool) in the contrast `patch`, edges sub-pixel."""
    cols, rows = np.flatnonzero(core.any(axis=0)), np.flatnonzero(core.any(axis=1))
    if cols.size == 0:
        return None
    weights = np.where(_grow(_grow(core)), np.maximum(patch, 0.0), 0.0)
    col_profile, row_profile = weights.max(axis=0), weights.max(axis=1)
    left = _edge(col_profile, int(cols[0]), -1, fraction)
    right = _edge(col_profile, int(cols[-1]), +1, fraction)
    top = _edge(row_profile, int(rows[0]), -1, fraction)
    bottom = _edge(row_profile, int(rows[-1]), +1, fraction)
    width, height = right - left, bottom - top
    if width <= 0 or height <= 0:
        return None
    return (left + right) / 2, (top + bottom) / 2, width, height


def _grow(mask: np.ndarray) -> np.ndarray:
    """`mask` grown by one pixel in the 8-neighbourhood (the anti-aliased rim around the core)."""
    grown = mask.copy()
    grown[1:] |= mask[:-1]
    grown[:-1] |= mask[1:]
    grown[:, 1:] |= grown[:, :-1].copy()
    grown[:, :-1] |= grown[:, 1:].copy()
    return grown


def create(**settings: Any) -> ContrastDetector:
    """Entry point `contrast`: a ContrastDetector with ContrastSettings(**settings)."""
    return ContrastDetector(ContrastSettings(**settings))
