"""`contrast`: a classical small-target detector for aircraft against the sky (no model, no training).

Pipeline per image (a whole frame or a 640-px tile):
1. grey (a grey image as given: its info says `accepts_grey`); local contrast |pixel - background|, the background a (2 kernel + 1) x kernel box mean (or, with
   `background="morphology"`, black-hat / top-hat with a kernel square); both polarities at once, since a
   sunlit airliner is part bright, part dark;
2. the contrast averaged over short box filters, the max kept: a 5 x 1 line (a distant airliner seen head-on is
   mostly a 1-px line of wing), 1 x 3 (the fin), 3 x 2 (lights, blobs). Averaging before thresholding lifts a
   thin target over the noise ~2x, where smoothing the grey image would cancel a half-bright, half-dark wing;
3. sky mask: rows above the horizon (`horizon="auto"` estimates it, see `horizon.py`; or a row, or "none"),
   and a band of `below_horizon_px` rows below it: near the threshold an aircraft is lower than a tower camera and
   is seen against the ground. Around the horizon the grey image is first flattened by its own per-row background
   (`_flatten_horizon`: the median of each row over 128-px blocks), so the sky -> ground step itself gives no
   contrast while an aircraft crossing it keeps all of its own;
4. threshold adaptive to the image: median + `k_sigma` x the spread of the sky's response, the spread read off
   its 99th percentile (the tail decides false alarms), never below `min_contrast` grey levels;
5. `cv2.findContours` on the (slightly dilated) binary image; side-by-side parts of one aircraft (landing
   lights, wing-tip lights at dusk) are joined;
6. per blob, hysteresis growth over connected pixels above a low level (`grow_k_sigma`), eroded by the widest
   response filter: the faint wing tips the threshold cut off (box width is the position model's range cue);
   sub-pixel box edges where the contrast falls to `edge_fraction` of its local plateau (linear interpolation
   between pixel centres): the width from the grown blob, the centre and the height from the core; score from
   contrast over spread (halved below the horizon: such a blob only continues a track); size and aspect filters;
7. lights: a blob far brighter than a dark sky with nothing above it is the landing lights alone (at dawn the
   fin and body are lost in the noise), so the box centre moves up `lights_lift` x its width, where the
   aircraft's tight box has its centre (measured on rendered B737-800s); once the two landing lights are
   resolved (two peaks with a dip between), a lit blob is at least their separation / `lights_span_ratio` wide:
   they sit in the wing roots, a known part of the span, while the wings beyond them fade into the dawn noise.

Tuned on rendered WSSS clips (`python benchmarks/detector_bench.py`); the defaults hold < 1 false detection per 100
frames there. The contrast of an airliner at 8-10 NM at noon is a few grey levels, so that is where it misses;
the detector's info asks for tiles and a running mean of `temporal_frames` (6) frames, which the CLI, bundles
and the runtime apply (`towerkit.detect.temporal`).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.detect.detections import Detections
from towerkit.detect.protocol import DetectorInfo, check_image

__all__ = ["ContrastDetector", "ContrastSettings", "create"]

VERSION = "1"
#: Scores are snr / (snr + k_sigma) > 0.5 for blobs above the threshold; those not wholly in the sky above the
#: horizon (the sky-only mask's: below_horizon_px = 0) are halved, under CONTINUATION_SCORE, so the detection stage follows an aircraft onto the ground but never
#: acquires one there (`DetectorInfo.continuation_score`).
GROUND_SCORE_FACTOR = 0.5
CONTINUATION_SCORE = 0.5


class ContrastSettings(BaseModel):
    """Every knob of the contrast detector (defaults tuned on rendered WSSS clips, see docs)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kernel_px: int = Field(15, ge=3)  # background box (2k+1) x k, or morphology square; > an aircraft's thickness
    smooth_px: tuple[int, int] = (1, 1)  # box filter (width, height) on the grey image first; (1, 1) = none
    response_smooth_px: list[tuple[int, int]] = [(5, 1), (1, 3), (3, 2)]  # box filters (w, h) on the contrast,
    # the max is kept: lines of wing (5 x 1), the fin (1 x 3), small blobs (3 x 2)
    polarity: Literal["both", "dark", "bright"] = "both"
    background: Literal["mean", "morphology"] = "mean"  # local background: a box mean, or closing/opening
    k_sigma: float = Field(7.0, gt=0)  # threshold = median response + k_sigma x its spread (see _threshold)
    min_contrast: float = Field(1.0, ge=0)  # grey levels; the threshold never goes below it
    merge_gap_px: int = Field(1, ge=0)  # blobs this close join (wing fragments)
    edge_fraction: tuple[float, float] = (0.2, 0.4)  # (x, y): box edge where contrast falls to this part of
    # its local plateau (low along x: wing tips fade out)
    grow_k_sigma: float = Field(3.0, gt=0)  # hysteresis: a blob's side edges grow over connected pixels above
    # median + grow_k_sigma x spread (the faint wing tips the threshold cuts off)
    grow_px: int = Field(24, ge=0)  # the growth looks at most this far beyond the blob's rectangle
    size_offset_px: tuple[float, float] = (2.0, 0.0)  # added to every box's (w, h): the wing tips still lost
    # in the noise (not to a width from the landing lights' span); the median width bias on rendered B737-800
    # clips (-2.2 px, WSSS test scenarios of master seed 1, not the benchmark's seed 0), height -0.3 px left alone;
    # on the development seed's it leaves the 8-10 NM widths within 0.7 px (docs/RENDER.md)
    lights_ratio: float = Field(0.5, gt=0)  # a blob whose peak is this x the sky's grey level above it is lights
    lights_lift: float = Field(0.1, ge=0)  # lights only (dawn, night): the aircraft's box centre lies this x the
    # box width above theirs (the fin and body are too dark to see; measured on rendered B737-800s); 0 = off
    lights_span_ratio: float = Field(0.18, ge=0)  # lit blobs (dawn, night): the two landing lights sit in the wing
    # roots, this x the span apart (+-9 % of a B737-800's span), so once they are resolved (two peaks, about 8 NM
    # and nearer) the box is at least their separation / this wide: the wings beyond them are lost in the dawn
    # noise; 0 = off
    min_area_px: int = Field(2, ge=1)  # pixels above threshold
    min_size_px: float = Field(2.0, ge=0)  # longer box side at least
    max_size_px: float = Field(400.0, gt=0)
    max_aspect: float = Field(24.0, gt=1)  # longer / shorter side at most (a row of lights at dusk is ~12)
    wing_gap_fraction: float = Field(1.0, ge=0)  # side-by-side parts this close (x their width) are one aircraft
    horizon: Literal["auto", "none"] | int = "auto"  # "auto", "none" (all sky), or the first ground row
    horizon_margin_px: int = Field(8, ge=0)  # sky ends this far above the horizon (the background box sees past);
    # only with below_horizon_px = 0
    below_horizon_px: int = Field(96, ge=0)  # blobs may lie this far below the horizon line, where the image is
    # flattened by its per-row background first (an aircraft in its last ~1 NM is lower than the tower's camera:
    # measured on rendered WSSS approaches, wsss-cam2 lost every aircraft in its last NM with a sky-only mask);
    # 0 = the sky only, ending horizon_margin_px above the horizon
    band_px: int = Field(64, ge=8)
    horizon_min_step: float = Field(8.0, gt=0)
    max_candidates: int = Field(64, ge=1)  # strongest blobs refined per image
    class_id: int = 4  # COCO airplane, the same id the YOLO backends report
    temporal_frames: int = Field(6, ge=1, le=64)  # the running mean it is tuned on (its info says so, and the
    # CLI, bundles and the runtime apply it): at 8-10 NM by day the aircraft is a few grey levels above the noise


class ContrastDetector:
    """Callable `image -> Detections`; stateless, so one instance may serve several cameras."""

    def __init__(self, settings: ContrastSettings) -> None:
        import cv2

        self.settings = settings
        self.info = DetectorInfo(name="contrast", version=VERSION, input_size_px=None, wants_tiling=True,
                                 temporal_frames=settings.temporal_frames, accepts_grey=True,
                                 continuation_score=CONTINUATION_SCORE if settings.below_horizon_px > 0 else 0.0,
                                 confirm_frames=2)
        self._kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (settings.kernel_px, settings.kernel_px))
        # box filters as separable kernels: sepFilter2D (uint8 -> float32) is the fastest OpenCV path for them
        self._smoothing = [(np.full(w, 1.0 / w, np.float32), np.full(h, 1.0 / h, np.float32))
                           for w, h in settings.response_smooth_px]
        gap = settings.merge_gap_px
        self._dilate = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * gap + 1, 2 * gap + 1)) if gap else None

    def __call__(self, image: np.ndarray) -> Detections:
        import cv2

        from towerkit.detect.backends.horizon import horizon_rows

        s = self.settings
        check_image(image, grey=True)
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        h, w = gray.shape
        line = self._horizon(gray)
        horizon = horizon_rows(line, w, s.band_px, h)  # first ground row per band (h: no horizon)
        sky_end = self._sky_rows(horizon, line is not None, h)  # first row per band where no blob may lie
        if sky_end.max() <= 0:
            return Detections.empty()
        rows = int(min(h, sky_end.max() + s.kernel_px))  # nothing further down can reach a sky pixel
        g = gray[:rows]
        if line is not None and s.below_horizon_px > 0:
            g = _flatten_horizon(g, line, s.kernel_px + s.horizon_margin_px)
        if s.smooth_px != (1, 1):
            g = cv2.blur(g, s.smooth_px)
        response = self._smooth(self._local_contrast(g))
        sky = self._sky_mask(sky_end, rows, w)
        threshold, centre, spread = self._threshold(response, self._statistics_mask(sky, horizon, line is not None))
        binary = cv2.compare(response, threshold, cv2.CMP_GT) & sky
        if self._dilate is not None:
            binary = cv2.dilate(binary, self._dilate)
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return Detections.empty()
        rects = np.array([cv2.boundingRect(c) for c in contours], dtype=np.int64).reshape(-1, 4)
        return self._boxes(rects, g, response, threshold, centre, spread, sky_end, horizon)

    # stages -------------------------------------------------------------------------------------------------
    def _smooth(self, contrast: np.ndarray) -> np.ndarray:
        """The max over the `response_smooth_px` box averages of `contrast` (float32, so the averages keep their
        fractions of a grey level); `contrast` itself when there are none."""
        import cv2

        smoothed = None
        for kx, ky in self._smoothing:
            one = cv2.sepFilter2D(contrast, cv2.CV_32F, kx, ky, borderType=cv2.BORDER_REPLICATE)
            smoothed = one if smoothed is None else cv2.max(smoothed, one)
        return contrast if smoothed is None else smoothed

    def _patch(self, g: np.ndarray, response: np.ndarray, rect: np.ndarray, threshold: float
               ) -> tuple[np.ndarray, int, int]:
        """The response around one blob (2 px beyond its rectangle, plus room for the growth) and the patch's
        origin, for measuring its box.

        With the box-mean background the response is recomputed there with the blob itself left out of the
        mean (a normalised box filter over the other pixels): a strongly dark or bright target pulls the mean
        around it and would leave a halo that grows its box."""
        import cv2

        s = self.settings
        x, y, w, h = (int(v) for v in rect)
        rows, width = response.shape
        m = 2 + min(s.grow_px, max(w, h) // 2 + 4)
        x0, y0, x1, y1 = max(x - m, 0), max(y - m, 0), min(x + w + m, width), min(y + h + m, rows)
        if s.background != "mean":
            return np.asarray(response[y0:y1, x0:x1], dtype=np.float32), x0, y0
        kw, kh = 2 * s.kernel_px + 1, s.kernel_px
        # the patch plus the background box's reach, and the pixels that belong to the target in it
        X0, Y0 = max(x0 - kw // 2 - 2, 0), max(y0 - kh // 2 - 2, 0)
        X1, Y1 = min(x1 + kw // 2 + 2, width), min(y1 + kh // 2 + 2, rows)
        area = g[Y0:Y1, X0:X1].astype(np.float32)
        keep = (response[Y0:Y1, X0:X1] <= threshold).astype(np.float32)
        keep = cv2.erode(keep, np.ones((3, 3), np.uint8))  # also leave out the target's faint rim
        weight = cv2.blur(keep, (kw, kh), borderType=cv2.BORDER_REPLICATE)
        mean = cv2.blur(area * keep, (kw, kh), borderType=cv2.BORDER_REPLICATE)
        background = np.where(weight > 0.05, mean / np.maximum(weight, 1e-6), cv2.blur(area, (kw, kh)))
        contrast = self._signed(area - background)
        local = self._smooth(np.ascontiguousarray(contrast, dtype=np.float32))
        return local[y0 - Y0:y1 - Y0, x0 - X0:x1 - X0], x0, y0

    def _signed(self, difference: np.ndarray) -> np.ndarray:
        """Contrast of the wanted polarity from pixel - background."""
        polarity = self.settings.polarity
        if polarity == "both":
            return np.abs(difference)
        return np.maximum(-difference, 0.0) if polarity == "dark" else np.maximum(difference, 0.0)

    def _local_contrast(self, g: np.ndarray) -> np.ndarray:
        """|pixel - local background| (uint8), by morphology (black-hat / top-hat) or against a box mean."""
        import cv2

        s = self.settings
        if s.background == "mean":
            background = cv2.blur(g, (2 * s.kernel_px + 1, s.kernel_px))
            if s.polarity == "both":
                return cv2.absdiff(g, background)
            return cv2.subtract(background, g) if s.polarity == "dark" else cv2.subtract(g, background)
        dark = cv2.morphologyEx(g, cv2.MORPH_BLACKHAT, self._kernel) if s.polarity != "bright" else None
        bright = cv2.morphologyEx(g, cv2.MORPH_TOPHAT, self._kernel) if s.polarity != "dark" else None
        return dark if bright is None else bright if dark is None else cv2.max(dark, bright)

    def _horizon(self, gray: np.ndarray) -> tuple[float, float] | None:
        """The horizon line (row = intercept + slope x column) as `horizon` says, or None: all sky."""
        from towerkit.detect.backends.horizon import estimate_horizon

        s = self.settings
        if s.horizon == "none":
            return None
        if s.horizon == "auto":
            return estimate_horizon(gray, s.band_px, s.horizon_min_step)
        return float(s.horizon), 0.0

    def _sky_rows(self, horizon: np.ndarray, seen: bool, height: int) -> np.ndarray:
        """Per band of columns, the first row where no blob may lie: below_horizon_px under the `horizon` rows (or
        horizon_margin_px above them when that is 0); the image's height when no horizon is `seen`."""
        s = self.settings
        if not seen:
            return horizon
        if s.below_horizon_px > 0:
            return np.minimum(horizon + s.below_horizon_px, height)
        return self._sky_only_rows(horizon)

    def _sky_only_rows(self, horizon: np.ndarray) -> np.ndarray:
        """Where the sky-only mask ends: horizon_margin_px above the horizon (the background box sees past it)."""
        return np.maximum(horizon - self.settings.horizon_margin_px, 0)

    def _statistics_mask(self, mask: np.ndarray, horizon: np.ndarray, seen: bool) -> np.ndarray:
        """Where the threshold's statistics are read: the sky only, ending horizon_margin_px above the horizon
        (ground texture in the band below it would raise the threshold for the sky's faint aircraft), or the whole
        detection `mask` when that leaves too little sky (a window mostly below the horizon)."""
        if not seen or self.settings.below_horizon_px == 0:
            return mask
        sky = self._sky_mask(self._sky_only_rows(horizon), *mask.shape)
        return sky if int(np.count_nonzero(sky)) >= 256 * 64 else mask

    def _sky_mask(self, sky_end: np.ndarray, rows: int, width: int) -> np.ndarray:
        band = self.settings.band_px
        mask = np.zeros((rows, width), dtype=np.uint8)
        for i, end in enumerate(sky_end):
            mask[:end, i * band:(i + 1) * band] = 255
        return mask

    def _threshold(self, response: np.ndarray, sky: np.ndarray) -> tuple[float, float, float]:
        """(threshold, median, spread) of the response over the sky, sampled on a grid of every 8th row and
        column (denser in small images such as ROI tiles).

        The spread is read off the tail, (99th percentile - median) / 2.326 (a Gaussian's), not the MAD: the
        contrast of noise is peaked and quantised, so its MAD says little about the far tail that decides the
        false alarms."""
        s = self.settings
        step = int(np.clip(np.sqrt(response.size / 4096.0), 1, 8))
        sample = response[::step, ::step][sky[::step, ::step] > 0]
        if sample.size < 256:
            return max(s.min_contrast, 1.0), 0.0, 1.0
        centre, tail = (float(v) for v in np.percentile(sample, [50.0, 99.0]))
        spread = max((tail - centre) / 2.326, 0.1)
        return max(centre + s.k_sigma * spread, s.min_contrast), centre, spread

    def _boxes(self, rects: np.ndarray, g: np.ndarray, response: np.ndarray, threshold: float, centre: float,
               spread: float, sky_end: np.ndarray, horizon: np.ndarray) -> Detections:
        s = self.settings
        peaks = [float(response[y:y + h, x:x + w].max()) for x, y, w, h in rects]
        bands = np.clip((rects[:, 0] + rects[:, 2] // 2) // s.band_px, 0, len(horizon) - 1)
        below = rects[:, 1] + rects[:, 3] > horizon[bands] - s.horizon_margin_px
        # strongest candidates first (ties by position), those in the sky before those below the horizon (ground
        # clutter never crowds a faint aircraft out), at most max_candidates of them
        order = sorted(range(len(rects)), key=lambda i: (bool(below[i]), -peaks[i], tuple(rects[i])))
        order = order[:s.max_candidates]
        boxes, snrs = [], []
        for i in order:
            patch, x0, y0 = self._patch(g, response, rects[i], threshold)
            patch = patch - centre
            core = patch > (threshold - centre)
            if core.sum() < s.min_area_px:
                continue
            low = min(s.grow_k_sigma * spread, threshold - centre)
            blob = _grown(core, patch > low, max((w for w, _ in s.response_smooth_px), default=1))
            box = _subpixel_box(patch, core, s.edge_fraction, blob)
            if box is None:
                continue
            bx, by, bw, bh = box
            grey = g[y0:y0 + patch.shape[0], x0:x0 + patch.shape[1]]
            lights = (s.lights_lift > 0 or s.lights_span_ratio > 0) and _lit(grey, core, s.lights_ratio)
            separation = _lights_separation(grey, core, s.lights_ratio) if lights and s.lights_span_ratio else None
            if lights and s.lights_lift > 0 and _lights_only(grey, core, blob, s.lights_ratio):
                by, bh = by - s.lights_lift * bw, bh + s.lights_lift * bw  # measured on the lights' own box
            if separation is not None:  # the span, less the offset that the faded tips of a seen wing need
                bw = max(bw, separation / s.lights_span_ratio - s.size_offset_px[0])
            boxes.append((bx + x0, by + y0, bw, bh))
            snrs.append((peaks[i] - centre) / spread)
        out, scores = [], []
        dw, dh = s.size_offset_px
        for (bx, by, bw, bh), snr in zip(*_merge_wing_parts(boxes, snrs, s.wing_gap_fraction, s.merge_gap_px)):
            longer, shorter = max(bw, bh), min(bw, bh)  # the filters judge what was seen, before the offset
            if longer < s.min_size_px or longer > s.max_size_px or longer > s.max_aspect * max(shorter, 0.5):
                continue
            band = min(max(int((bx + 0.5) // s.band_px), 0), len(sky_end) - 1)
            if by + bh / 2 > sky_end[band] + s.merge_gap_px:  # reaches into the ground
                continue
            out.append((bx, by, max(bw + dw, 0.5), max(bh + dh, 0.5)))
            # not wholly in the sky the sky-only mask reads (its bottom over horizon_margin_px above the horizon,
            # where the horizon's haze and the ground's texture are): may continue a track, never start one
            ground = by + bh / 2 > horizon[band] - s.horizon_margin_px + s.merge_gap_px
            scores.append(snr / (snr + s.k_sigma) * (GROUND_SCORE_FACTOR if ground else 1.0))
        if not out:
            return Detections.empty()
        return Detections(np.array(out), np.array(scores), np.full(len(out), s.class_id))


#: Columns over which `_flatten_horizon` takes each row's median (blocks at half this stride): wider than an
#: aircraft in the image a detector reads (tiling sends boxes wider than 64 px to a 2x downsampled window), so the
#: median is the background's, narrow enough that a slightly tilted horizon stays within a pixel in a block.
FLATTEN_BLOCK_PX = 128


def _row_background(zone: np.ndarray, block_px: int = FLATTEN_BLOCK_PX) -> np.ndarray:
    """(rows, width) float32: each row's median over blocks of `block_px` columns at half that stride, linearly
    interpolated between the blocks' centres (the background as the row's own pixels show it)."""
    rows, width = zone.shape
    if width <= block_px:
        return np.repeat(np.median(zone, axis=1, keepdims=True).astype(np.float32), width, axis=1)
    step = block_px // 2
    starts = list(range(0, width - block_px + 1, step))
    if starts[-1] != width - block_px:
        starts.append(width - block_px)
    medians = np.stack([np.median(zone[:, a:a + block_px], axis=1) for a in starts], axis=1).astype(np.float32)
    centres = np.asarray(starts, np.float64) + (block_px - 1) / 2.0
    columns = np.arange(width, dtype=np.float64)
    right = np.clip(np.searchsorted(centres, columns), 1, len(centres) - 1)
    t = np.clip((columns - centres[right - 1]) / (centres[right] - centres[right - 1]), 0.0, 1.0).astype(np.float32)
    return medians[:, right - 1] * (1.0 - t) + medians[:, right] * t


def _flatten_horizon(gray: np.ndarray, line: tuple[float, float], above_px: int) -> np.ndarray:
    """`gray` with the rows from `above_px` over the horizon's highest point down to its last row flattened: each
    pixel minus its row's background (`_row_background`) plus the background of the zone's first row, so the sky's
    gradient and the sky -> ground step vanish while whatever is not background (an aircraft crossing the horizon)
    keeps its contrast; the rows above are unchanged, and the zone joins them without a step."""
    height, width = gray.shape
    intercept, slope = line
    top = int(np.floor(min(intercept, intercept + slope * (width - 1)))) - above_px
    top = min(max(top, 0), height)
    if top >= height:
        return gray
    zone = gray[top:].astype(np.float32)
    background = _row_background(zone)
    flat = zone - background + background[:1]
    out = gray.copy()
    out[top:] = np.clip(np.rint(flat), 0, 255).astype(np.uint8)
    return out


def _merge_wing_parts(boxes: list[tuple[float, float, float, float]], snrs: list[float], gap_fraction: float,
                      gap_y_px: float) -> tuple[list[tuple[float, float, float, float]], list[float]]:
    """Join boxes that are parts of one aircraft seen head-on: side by side (horizontal gap at most
    `gap_fraction` x the wider one's width, rows overlapping within gap_y_px), as the landing lights, the
    wing-tip lights and a faint wing between them are at dusk. The joined box is the union; its SNR the best."""
    boxes = [tuple(b) for b in boxes]
    snrs = list(snrs)
    merged = True
    while merged and len(boxes) > 1:
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                (xa, ya, wa, ha), (xb, yb, wb, hb) = boxes[i], boxes[j]
                gap_x = abs(xa - xb) - (wa + wb) / 2
                gap_y = abs(ya - yb) - (ha + hb) / 2
                if gap_x <= gap_fraction * max(wa, wb) and gap_y <= gap_y_px:
                    x0, y0 = min(xa - wa / 2, xb - wb / 2), min(ya - ha / 2, yb - hb / 2)
                    x1, y1 = max(xa + wa / 2, xb + wb / 2), max(ya + ha / 2, yb + hb / 2)
                    boxes[i] = ((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0)
                    snrs[i] = max(snrs[i], snrs[j])
                    del boxes[j], snrs[j]
                    merged = True
                    break
            if merged:
                break
    return boxes, snrs


def _lit(gray: np.ndarray, core: np.ndarray, ratio: float) -> bool:
    """True when a blob's brightest pixel stands at least `ratio` x the sky's grey level above the sky: emissive
    lights against a dark sky, never a sunlit skin (a bright sky leaves no room above it)."""
    sky = float(np.median(gray))
    return float(gray[core].max()) - sky >= ratio * max(sky, 1.0)


def _lights_only(gray: np.ndarray, core: np.ndarray, blob: np.ndarray, ratio: float) -> bool:
    """True when a blob is an aircraft's lights and nothing above them: its brightest pixel stands at least
    `ratio` x the sky's grey level above the sky (emissive lights against a dark sky, never a sunlit skin), and
    the core's top is lights too (within the response filters' 2-row spread) with nothing faint grown above it
    (a dark fin or body above the lights, when the camera sees one, makes the box right as it is)."""
    sky = float(np.median(gray))
    bright = ratio * max(sky, 1.0)
    top = int(np.argmax(core.any(axis=1)))
    if float(gray[core].max()) - sky < bright or float(gray[top:top + 3][core[top:top + 3]].max()) - sky < bright:
        return False
    return bool(np.argmax(blob.any(axis=1)) >= top - 2)


def _lights_separation(gray: np.ndarray, core: np.ndarray, ratio: float, dip: float = 0.7) -> float | None:
    """Distance (px) between the two landing lights of a lights-only blob, or None when they are not resolved.

    Per column, the brightest pixel of the core's rows above the sky; the two lights are the highest peak and the
    highest one beyond a dip below `dip` x the lower of the two (so one bloomed light, or two merged at range,
    give None); each light's column is the centroid of its side of the dip (within 2 px of its peak), weighted by
    brightness above the `ratio` x sky level that marks lights (as `_lights_only`), which a saturated light keeps."""
    rows = np.flatnonzero(core.any(axis=1))
    cols = np.flatnonzero(core.any(axis=0))
    if cols.size < 3:
        return None
    sky = float(np.median(gray))
    lo, hi = int(cols[0]), int(cols[-1]) + 1
    profile = gray[rows[0]:rows[-1] + 1, lo:hi].astype(np.float64).max(axis=0) - sky
    weight = np.maximum(profile - ratio * max(sky, 1.0), 0.0)
    first = int(np.argmax(profile))
    best = None
    for other in range(len(profile)):
        a, b = sorted((first, other))
        if b - a < 2:
            continue
        low = float(profile[a:b + 1].min())
        if low < dip * min(profile[a], profile[b]) and weight[other] > 0 and (
                best is None or profile[other] > profile[best]):
            best = other
    if best is None:
        return None
    a, b = sorted((first, best))
    split = a + int(np.argmin(profile[a:b + 1]))
    centres = []
    for peak, start, stop in ((a, max(a - 2, 0), split), (b, split + 1, min(b + 3, len(profile)))):
        w = weight[max(start, peak - 2):min(stop, peak + 3)]
        x = np.arange(max(start, peak - 2), min(stop, peak + 3), dtype=np.float64)
        if w.sum() <= 0:
            return None
        centres.append(float((x * w).sum() / w.sum()))
    return centres[1] - centres[0]


def _grown(core: np.ndarray, low: np.ndarray, spread_px: int = 5) -> np.ndarray:
    """`core` (bool) plus every 8-connected component of `low` (bool) that touches it (hysteresis growth),
    eroded along rows by the widest response filter (`spread_px`: the response of a target reaches that far
    past it) and joined with `core` again."""
    import cv2

    count, labels = cv2.connectedComponents((low | core).astype(np.uint8), connectivity=8)
    touched = np.unique(labels[core])
    grown = low | core if count <= 2 else np.isin(labels, touched[touched > 0])
    eroded = cv2.erode(grown.astype(np.uint8), np.ones((1, spread_px), np.uint8), borderType=cv2.BORDER_REPLICATE)
    return eroded.astype(bool) | core


def _edge(profile: np.ndarray, first: int, direction: int, fraction: float) -> float:
    """Sub-pixel position (pixel-centre coordinates of `profile`) of the outer edge starting at index `first`
    (the outermost blob pixel) going outwards in `direction` (-1 left/up, +1 right/down): where the profile falls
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


def _subpixel_box(contrast: np.ndarray, core: np.ndarray, fraction: tuple[float, float],
                  grown: np.ndarray | None = None) -> tuple[float, float, float, float] | None:
    """(x, y, w, h) in patch pixels of the blob `core` (bool), edges sub-pixel from the per-column and per-row
    maxima of `contrast` over the blob and a 2-px rim around it. The width comes from `grown` (the blob after
    hysteresis growth, default `core`: wing tips fade into the sky), the centre from the core: a head-on
    airliner's wings are symmetric, while growth reaching into noise or compression artefacts is not. Top and
    bottom stay with the core: growing there picks up the vertical filters' spread and ringing below the body."""
    grown = core if grown is None else grown | core
    cols, rows = np.flatnonzero(core.any(axis=0)), np.flatnonzero(core.any(axis=1))
    if cols.size == 0:
        return None
    positive = np.maximum(contrast, 0.0)
    core_weights = np.where(_grow(_grow(core)), positive, 0.0)
    col_profile, row_profile = core_weights.max(axis=0), core_weights.max(axis=1)
    left = _edge(col_profile, int(cols[0]), -1, fraction[0])
    right = _edge(col_profile, int(cols[-1]), +1, fraction[0])
    width = right - left
    if grown is not core:
        wide = np.flatnonzero(grown.any(axis=0))
        wide_profile = np.where(_grow(_grow(grown)), positive, 0.0).max(axis=0)
        width = max(width, _edge(wide_profile, int(wide[-1]), +1, fraction[0])
                    - _edge(wide_profile, int(wide[0]), -1, fraction[0]))
    top = _edge(row_profile, int(rows[0]), -1, fraction[1])
    bottom = _edge(row_profile, int(rows[-1]), +1, fraction[1])
    height = bottom - top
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


create.settings_model = ContrastSettings  # type: ignore[attr-defined]  # `towerkit detectors show contrast`
