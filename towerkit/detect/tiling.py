"""The paper's auto-segmentation: detect on tiles, then again on a tile centred on each hit, then merge.

A 1920 x 1080 frame is padded (black, bottom and right) to 1920 x 1280 and cut into six 640 x 640 tiles, which
are numpy views, not copies. Each tile goes through the detector; the boxes are mapped to frame pixels. An aircraft
on a tile seam comes back cut in two, so a second pass runs the detector on a tile centred on each coarse hit
(clamped to the frame); boxes too large for a tile are re-detected on a 2x tile downsampled to the tile size. A box
that touches a tile edge lying inside the frame is cut by that edge: it is never final on its own, and the second
pass replaces it. Duplicates are merged by deterministic NMS (`towerkit.detect.nms`). Boxes whose centre falls in
the padding are dropped.

Overlap slicing (`overlap_frac > 0`, like SAHI's sliced inference) cuts overlapping tiles instead, the last of
each row and column ending on the frame's edge; an aircraft narrower than the overlap is whole in some tile.
`max_windows` caps the second pass at the strongest coarse hits, and overlapping windows are merged
(`merge_windows`): a hit lying whole inside a window already opened for a stronger hit, with room around it (its
own size, or the frame's edge), is looked up in that window's boxes instead of opening one more window, so a
cluster of hits costs one detector call. A backend with `detect_batch` gets all tiles of a frame in one call.

ROI mode (`TiledDetector.detect(image, hints=[(x, y), ...])`) runs the detector only on small tiles centred on
the positions predicted from the previous frame and falls back to full tiling when any hint finds nothing;
the detection stage (`towerkit.detect.stage`) makes the prediction (`towerkit.detect.roi.BoxSelector`).

The geometry helpers are pure numpy functions; `TiledDetector` is the one wrapper, around any callable
`image -> Detections`. Neither ever writes to the caller's image. Images are H x W x 3 BGR or H x W grey (for
backends that read grey), or a lazily evaluated frame (`towerkit.detect.temporal.MeanFrame`: `shape`,
`window(x0, y0, side)`, `full()`), of which an ROI pass computes only the windows it reads.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from towerkit.detect.detections import Detections, centres_inside
from towerkit.detect.nms import nms, stable_order
from towerkit.detect.protocol import DetectorInfo, check_image
from towerkit.errors import DetectorError

__all__ = [
    "TiledDetector", "TilingConfig", "centred_origin", "crop_window", "downsample", "drop_outside",
    "inner_edge_mask", "overlapping_origins", "pad_to_multiple", "tile_origins", "tiles",
]

DetectFn = Callable[[np.ndarray], Detections]
#: A window looked at: (x0, y0, extent in frame pixels, downsample factor).
Window = tuple[int, int, int, int]


class TilingConfig(BaseModel):
    """How frames are cut and merged; the defaults are the paper's (640-px tiles, second pass on)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    tile_px: int = Field(640, ge=32)
    second_pass: bool = True
    nms_iou: float = Field(0.5, ge=0.0, le=1.0)
    class_agnostic_nms: bool = True
    roi_tile_px: int = Field(256, ge=32)  # ROI-mode tile side (smaller than tile_px: ROI mode must be cheap)
    large_box_fraction: float = Field(0.5, gt=0.0, le=1.0)  # boxes >= this x tile go to a 2x downsampled tile
    #: A window (ROI or second pass) holds a box of at most this fraction of its area, else the next larger one is
    #: used: a backend's adaptive threshold reads the window's own statistics (contrast: the 99th percentile of
    #: its response), and an aircraft near the threshold that fills a few per cent of a 256-px window raises it
    #: into the aircraft, whose box then shrinks to its strongest parts (rendered noon approach of the development
    #: seed: -38 % width, std 15 %, at 70-100 px; 1 %: +7 %, std 2.5 %; 0.5 % sent those boxes to the 2x
    #: downsampled window: -9 %, std 11 %).
    max_box_area_fraction: float = Field(0.01, gt=0.0, le=1.0)
    edge_margin_px: float = Field(1.5, ge=0.0)  # a box this close to an inner tile edge counts as cut by it
    #: Second-pass windows per frame: the strongest coarse hits only (cost stays bounded on cluttered frames:
    #: every window is one more detector call); the other hits are kept as found unless a tile edge cut them.
    max_windows: int | None = Field(32, ge=1)
    #: A second-pass hit inside a window already opened (whole, with its own size of room around it) reuses that
    #: window's boxes instead of opening another: overlapping windows are merged.
    merge_windows: bool = True
    #: Overlap slicing like SAHI's: > 0 replaces the padded grid by tiles overlapping by this fraction of a tile,
    #: the last of each row and column moved back to end on the frame's edge (no padding). An aircraft narrower
    #: than the overlap is whole in some tile, so seams need no second pass (set second_pass=false to save it).
    overlap_frac: float = Field(0.0, ge=0.0, lt=0.9)

    @model_validator(mode="after")
    def _roi_not_larger(self) -> TilingConfig:
        if self.roi_tile_px > self.tile_px:
            raise ValueError(f"roi_tile_px ({self.roi_tile_px}) must not exceed tile_px ({self.tile_px})")
        return self


# pure geometry ------------------------------------------------------------------------------------------------
def pad_to_multiple(image: np.ndarray, tile_px: int) -> np.ndarray:
    """`image` grown with black rows/columns at the bottom/right to a multiple of `tile_px` (a new array), or a
    read-only view of `image` itself when it already is one."""
    h, w = image.shape[:2]
    ph, pw = -(-h // tile_px) * tile_px, -(-w // tile_px) * tile_px
    if (ph, pw) == (h, w):
        view = image.view()
        view.setflags(write=False)
        return view
    out = np.zeros((ph, pw, *image.shape[2:]), dtype=image.dtype)
    out[:h, :w] = image
    return out


def tile_origins(height_px: int, width_px: int, tile_px: int) -> list[tuple[int, int]]:
    """Top-left corners (x0, y0) of the grid of `tile_px` tiles covering a height x width image, row by row."""
    return [(x0, y0) for y0 in range(0, height_px, tile_px) for x0 in range(0, width_px, tile_px)]


def tiles(padded: np.ndarray, tile_px: int) -> Iterator[tuple[int, int, np.ndarray]]:
    """(x0, y0, view) for each tile of an already padded frame; the views share memory and are read-only."""
    for x0, y0 in tile_origins(padded.shape[0], padded.shape[1], tile_px):
        view = padded[y0:y0 + tile_px, x0:x0 + tile_px]
        view.setflags(write=False)
        yield x0, y0, view


def overlapping_origins(height_px: int, width_px: int, tile_px: int, overlap_frac: float) -> list[tuple[int, int]]:
    """Top-left corners (x0, y0) of overlapping `tile_px` slices (stride tile x (1 - overlap)), row by row; the last
    slice of each row and column ends on the frame's edge, so every pixel is covered and no slice needs padding
    (a frame smaller than a tile gets one slice at (0, 0))."""
    stride = max(1, int(round(tile_px * (1.0 - overlap_frac))))

    def starts(size: int) -> list[int]:
        if size <= tile_px:
            return [0]
        return sorted({*range(0, size - tile_px, stride), size - tile_px})

    return [(x0, y0) for y0 in starts(height_px) for x0 in starts(width_px)]


def centred_origin(cx: float, cy: float, window_px: int, width_px: int, height_px: int) -> tuple[int, int]:
    """Top-left corner of a `window_px` square centred on (cx, cy), clamped so it stays inside the frame
    (at the top-left corner when the frame is smaller than the window)."""
    x0 = int(np.floor(cx + 0.5)) - window_px // 2
    y0 = int(np.floor(cy + 0.5)) - window_px // 2
    return min(max(x0, 0), max(width_px - window_px, 0)), min(max(y0, 0), max(height_px - window_px, 0))


def crop_window(image: np.ndarray, x0: int, y0: int, window_px: int) -> np.ndarray:
    """The `window_px` square at (x0, y0): a read-only view when it lies inside `image`, else a copy with the
    part outside the frame black (frames smaller than the window)."""
    h, w = image.shape[:2]
    if x0 >= 0 and y0 >= 0 and x0 + window_px <= w and y0 + window_px <= h:
        view = image[y0:y0 + window_px, x0:x0 + window_px]
        view.setflags(write=False)
        return view
    out = np.zeros((window_px, window_px, *image.shape[2:]), dtype=image.dtype)
    xs, ys = max(x0, 0), max(y0, 0)
    xe, ye = min(x0 + window_px, w), min(y0 + window_px, h)
    if xe > xs and ye > ys:
        out[ys - y0:ye - y0, xs - x0:xe - x0] = image[ys:ye, xs:xe]
    return out


def downsample(image: np.ndarray, factor: int) -> np.ndarray:
    """Block mean over `factor` x `factor` pixels (rounded), uint8 in and out; size must divide by `factor`.

    Output pixel i covers input pixels factor*i .. factor*i + factor - 1, so an output coordinate u maps back to
    factor * u + (factor - 1) / 2 in the input (pixel-centre convention)."""
    if factor == 1:
        return image
    h, w = image.shape[:2]
    blocks = image.reshape(h // factor, factor, w // factor, factor, *image.shape[2:]).astype(np.uint32)
    total = blocks.sum(axis=(1, 3))
    return ((total + factor * factor // 2) // (factor * factor)).astype(image.dtype)


def inner_edge_mask(dets: Detections, x0: int, y0: int, window_px: int, width_px: int, height_px: int,
                    margin_px: float) -> np.ndarray:
    """(N,) bool: boxes (frame pixels) within `margin_px` of an edge of the window (x0, y0, window_px) that lies
    inside the frame, i.e. boxes the window may have cut. Window edges on the frame border cut nothing."""
    x, y, w, h = dets.xywh.T
    return (
        ((x - w / 2 <= x0 - 0.5 + margin_px) & (x0 > 0))
        | ((y - h / 2 <= y0 - 0.5 + margin_px) & (y0 > 0))
        | ((x + w / 2 >= x0 + window_px - 0.5 - margin_px) & (x0 + window_px < width_px))
        | ((y + h / 2 >= y0 + window_px - 0.5 - margin_px) & (y0 + window_px < height_px))
    )


def drop_outside(dets: Detections, width_px: int, height_px: int) -> Detections:
    """Boxes whose centre lies on the frame (pixel centres -0.5 .. size - 0.5); drops boxes found in padding."""
    return dets.filter(_centre_inside(dets, width_px, height_px))


# the wrapper ------------------------------------------------------------------------------------------------
class TiledDetector:
    """Runs any `image -> Detections` callable tile by tile (full pass) or on ROI tiles (hints)."""

    def __init__(self, detector: DetectFn, config: TilingConfig | None = None) -> None:
        self.detector = detector
        self.config = config or TilingConfig()
        inner = getattr(detector, "info", None)
        name = inner.name if isinstance(inner, DetectorInfo) else getattr(detector, "__name__", "detector")
        self.info = DetectorInfo(name=f"tiled-{name}", version=inner.version if inner else "0")
        self.last_pass = "none"  # "full" or "roi": which path the latest call took (benchmarks, trackers)
        self.last_windows = 0  # second-pass windows the latest full pass opened (detector calls; merged ones not)

    def __call__(self, image: np.ndarray) -> Detections:
        return self.detect(image)

    def detect(self, image: np.ndarray, hints: Sequence[Sequence[float]] | None = None) -> Detections:
        """Boxes in frame pixels. `hints`: predicted (x, y) or (x, y, w, h) of aircraft; ROI mode when given."""
        if isinstance(image, np.ndarray):
            check_image(image, grey=True)
        if hints:
            found, misses = self._windows(image, np.asarray([_as_box(h) for h in hints]),
                                          self.config.roi_tile_px, refine=False)
            if not misses:
                self.last_pass = "roi"
                return self._merge(found)
        self.last_pass = "full"
        return self._full(image if isinstance(image, np.ndarray) else image.full())

    def _full(self, image: np.ndarray) -> Detections:
        cfg, (h, w) = self.config, image.shape[:2]
        coarse_parts, cut_parts = [], []
        if cfg.overlap_frac > 0.0:
            grid = [(x0, y0, crop_window(image, x0, y0, cfg.tile_px))
                    for x0, y0 in overlapping_origins(h, w, cfg.tile_px, cfg.overlap_frac)]
        else:
            grid = list(tiles(pad_to_multiple(image, cfg.tile_px), cfg.tile_px))
        batch = getattr(self.detector, "detect_batch", None)  # one model call for every tile when the backend can
        found = batch([view for _, _, view in grid]) if callable(batch) else [self.detector(view) for _, _, view in grid]
        for (x0, y0, _), result in zip(grid, found):
            local = result.shifted(x0, y0)
            coarse_parts.append(local)
            cut_parts.append(inner_edge_mask(local, x0, y0, cfg.tile_px, w, h, cfg.edge_margin_px))
        coarse, cut = Detections.concatenate(coarse_parts), np.concatenate(cut_parts)
        keep = np.flatnonzero(_centre_inside(coarse, w, h))  # not in the padding
        keep = keep[stable_order(coarse.filter(keep))]  # strongest first: its window may cover the others
        coarse, cut = coarse.filter(keep), cut[keep]
        if cfg.overlap_frac > 0.0 and not cfg.second_pass:
            # overlap slicing: a box cut by a slice edge is whole in a neighbouring slice; keep the cut one only
            # when no whole box holds its centre (an aircraft wider than the overlap)
            whole = coarse.filter(~cut)
            return self._merge(coarse.filter(~cut | ~_centres_in(coarse.xywh, whole.xywh, cfg.edge_margin_px)))
        self.last_windows = 0
        if not cfg.second_pass or len(coarse) == 0:
            return self._merge(coarse)
        opened = coarse.xywh if cfg.max_windows is None else coarse.xywh[:cfg.max_windows]  # strongest first
        refined, _ = self._windows(image, opened, cfg.tile_px, refine=True)
        # a coarse hit the second pass saw again is replaced by it; one cut by a seam is never final on its own
        covered = _centres_in(coarse.xywh, refined.xywh, cfg.edge_margin_px)
        return self._merge(Detections.concatenate([refined, coarse.filter(~covered & ~cut)]))

    def _windows(self, image: np.ndarray, boxes: np.ndarray, side: int, refine: bool) -> tuple[Detections, int]:
        """Look again around each box, in the order given; returns the boxes found (frame pixels) and the number
        of boxes whose window found nothing. In the second pass (`refine`) a window reports only the aircraft it
        was opened for, and a hit already inside a box found whole by an earlier window is not looked at again
        (the other half of a seam aircraft)."""
        parts: list[Detections] = []
        opened: list[tuple[Window, Detections]] = []  # second-pass windows and all they found, for merging
        misses = 0
        for box in boxes:
            if refine and parts and _centres_in(box[None], Detections.concatenate(parts).xywh, 0.0)[0]:
                continue
            reused = self._reusable(image, box, side, opened) if refine and self.config.merge_windows else None
            if reused is not None:
                local = reused
            else:
                local, window = self._look(image, box, side)
                if refine:
                    opened.append((window, local))
                    self.last_windows += 1
            if refine:
                local = local.filter(_about(local.xywh, box, self.config.edge_margin_px))
            misses += len(local) == 0
            parts.append(local)
        return Detections.concatenate(parts), misses

    def _reusable(self, image: np.ndarray, box: np.ndarray, side: int,
                  opened: list[tuple[Window, Detections]]) -> Detections | None:
        """The boxes of an opened window that holds `box` whole with room around it (its own size, unless the
        window ends on the frame's edge there) at the scale `box` would get, or None."""
        h, w = image.shape[:2]
        size = float(max(box[2], box[3]))
        scale = self._window_for(box, side)[1]
        room = size + self.config.edge_margin_px * scale
        low, high = box[:2] - box[2:] / 2, box[:2] + box[2:] / 2
        for (x0, y0, extent, window_scale), found in opened:
            if window_scale != scale:
                continue
            start, end = np.array([x0, y0], float), np.array([x0 + extent, y0 + extent], float)
            at_edge_low, at_edge_high = start <= 0, end >= np.array([w, h])
            if (((low - room >= start) | at_edge_low) & ((high + room <= end) | at_edge_high)).all():
                return found
        return None

    def _look(self, image: np.ndarray, box: np.ndarray, side: int) -> tuple[Detections, Window]:
        """Detect on a window centred on `box`; boxes cut by the window are dropped, and when the one cut is
        `box`'s own object it is looked at again on the next larger window (tile, then 2 x tile downsampled),
        centred on the cut box. Returns the boxes and the window looked at last (x0, y0, extent px, scale)."""
        cfg, (h, w) = self.config, image.shape[:2]
        window_side, scale = self._window_for(box, side)
        centre = box[:2]
        while True:
            x0, y0 = centred_origin(centre[0], centre[1], window_side, w, h)
            crop = crop_window(image, x0, y0, window_side) if isinstance(image, np.ndarray) else \
                image.window(x0, y0, window_side)
            local = self.detector(downsample(crop, scale))
            if scale != 1:  # downsampled pixel u covers frame pixels scale*u .. scale*u + scale - 1
                local = local.scaled(scale).shifted((scale - 1) / 2, (scale - 1) / 2)
            local = local.shifted(x0, y0)
            cut = inner_edge_mask(local, x0, y0, window_side, w, h, cfg.edge_margin_px * scale)
            own_cut = cut & _about(local.xywh, box, cfg.edge_margin_px)
            if not own_cut.any() or scale == 2:
                return drop_outside(local.filter(~cut), w, h), (x0, y0, window_side, scale)
            largest = int(np.argmax(np.where(own_cut, local.xywh[:, 2:].max(axis=1), -1.0)))
            centre = local.xywh[largest, :2]
            window_side, scale = (cfg.tile_px, 1) if window_side < cfg.tile_px else (2 * cfg.tile_px, 2)

    def _window_for(self, box: np.ndarray, side: int) -> tuple[int, int]:
        """(window side, downsample factor) for a box (x, y, w, h): the smallest of side, tile, 2 x tile
        (downsampled to tile) that holds the box with room around it (its longer side under `large_box_fraction`
        of the window's) and keeps it a small part of the window (`max_box_area_fraction` of its area)."""
        cfg = self.config
        size, area = float(max(box[2], box[3])), float(box[2]) * float(box[3])
        for window in (side, cfg.tile_px):
            if size < cfg.large_box_fraction * window and area <= cfg.max_box_area_fraction * window * window:
                return window, 1
        return 2 * cfg.tile_px, 2

    def _merge(self, dets: Detections) -> Detections:
        return nms(dets, self.config.nms_iou, self.config.class_agnostic_nms)


def _as_box(hint: Sequence[float]) -> tuple[float, float, float, float]:
    values = [float(v) for v in hint]
    if len(values) == 2:
        return values[0], values[1], 1.0, 1.0
    if len(values) == 4:
        return values[0], values[1], values[2], values[3]
    raise DetectorError(f"a hint is (x, y) or (x, y, w, h) in pixels; received {hint!r}")


def _centre_inside(dets: Detections, width_px: int, height_px: int) -> np.ndarray:
    return centres_inside(dets.xywh, width_px, height_px)


def _centres_in(points_xywh: np.ndarray, boxes_xywh: np.ndarray, margin_px: float) -> np.ndarray:
    """(N,) bool: centre of each box in `points_xywh` inside some box of `boxes_xywh` grown by margin_px."""
    if len(boxes_xywh) == 0:
        return np.zeros(len(points_xywh), dtype=bool)
    half = boxes_xywh[None, :, 2:] / 2 + margin_px
    delta = np.abs(points_xywh[:, None, :2] - boxes_xywh[None, :, :2])
    return (delta <= half).all(axis=2).any(axis=1)


def _about(found_xywh: np.ndarray, target: np.ndarray, margin_px: float) -> np.ndarray:
    """(N,) bool: found boxes that are the target seen again (one holds the other's centre, within margin_px)."""
    found_in_target = _centres_in(found_xywh, target[None], margin_px)
    target_in_found = (np.abs(found_xywh[:, :2] - target[:2]) <= found_xywh[:, 2:] / 2 + margin_px).all(axis=1)
    return found_in_target | target_in_found
