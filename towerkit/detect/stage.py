"""The detection stage of one camera: one video frame's image -> its detections and the aircraft's box.

One stage, built from a `DetectorSpec`, serves `towerkit detect`, the detector benchmark and the runtime, so a clip
detected on the command line and the same clip run through a bundle give the same boxes. Per frame it
1. folds the frame into the running mean the spec (or the backend's info) asks for (`RunningMean`; 6 frames for
   `contrast`): a distant aircraft keeps its contrast while the sensor noise averages down; once the aircraft it
   follows moves fast (near the threshold), only as many of the latest frames as smear it by at most 1 px (its speed
   over the last 30 frames); the mean
   is evaluated only over the windows the backend reads (an ROI pass: one 256-px window), of grey frames when the
   backend reads grey (`DetectorInfo.accepts_grey`; frames may then be H x W grey, as `towerkit.detect.decode` reads
   them);
2. detects as the mode says: `direct` (whole frame), `tiled` (the paper's six tiles plus second pass) or `roi`
   (tiles to acquire, then one small tile around the aircraft's predicted box, a full pass in the same call on a
   miss, `roi.full_every_n_frames` for periodic full passes); `auto` is resolved here, once;
3. chooses the aircraft's box among the detections (`BoxSelector`, gate `roi.gate_px`), whose prediction is the
   next frame's ROI. A chosen box the frame's edge cuts (within `FRAME_EDGE_MARGIN_PX` of it) is followed but not
   handed on (`StageResult.cut`): its width and centre are the frame's, not the aircraft's, and a box 30 % narrow
   reads 40 % too far; once the predicted centre has left the frame the aircraft is forgotten, so no clutter near
   the edge continues it.

Example::

    from towerkit.detect.spec import DetectorSpec
    from towerkit.detect.stage import detection_stage

    stage = detection_stage(DetectorSpec(backend="contrast", mode="roi"), "wsss-cam1")
    result = stage(image_bgr)             # StageResult: every detection, and the aircraft's box or None
    print(len(result.detections), result.chosen_xywh, stage.last_pass)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from towerkit.detect.detections import Detections
from towerkit.detect.protocol import Detector, check_image
from towerkit.detect.roi import BoxSelector
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.temporal import RunningMean
from towerkit.detect.tiling import TiledDetector
from towerkit.errors import DetectorError

__all__ = ["DetectionStage", "StageResult", "detection_stage", "resolve_mode", "temporal_frames_for"]


@dataclass(frozen=True)
class StageResult:
    """One frame through the stage: all its detections and which of them is the aircraft (None: none found)."""

    detections: Detections
    chosen: int | None
    #: The aircraft's box was found but the frame's edge cuts it, so `chosen` is None (no measurement this frame).
    cut: bool = False

    @property
    def chosen_xywh(self) -> np.ndarray | None:
        """The aircraft's box (x, y, w, h) px (a copy), or None."""
        return None if self.chosen is None else self.detections.xywh[self.chosen].astype(np.float64)


def resolve_mode(backend: Detector, mode: str) -> str:
    """The mode a stage runs: `mode`, with "auto" -> "tiled" when the backend's info asks for tiles, else "direct"."""
    if mode == "auto":
        return "tiled" if getattr(getattr(backend, "info", None), "wants_tiling", False) else "direct"
    if mode not in ("direct", "tiled", "roi"):
        raise DetectorError(f"unknown detection mode {mode!r}; use auto, direct, tiled or roi")
    return mode


def temporal_frames_for(backend: Detector, requested: int | None) -> int:
    """The running-mean length to feed `backend`: `requested`, or when None what its info asks for (1 if its
    info says nothing, as a plugin's may not)."""
    if requested is not None:
        return int(requested)
    return int(getattr(getattr(backend, "info", None), "temporal_frames", 1) or 1)


class DetectionStage:
    """One camera stream's detection stage (stateful: the running mean and the aircraft's track); see the module
    docstring. `backend` is the detector `spec.backend` names, already built (`detection_stage` builds it)."""

    def __init__(self, backend: Detector, spec: DetectorSpec) -> None:
        self.backend = backend
        self.spec = spec
        self.mode = resolve_mode(backend, spec.mode)
        self.tiled = TiledDetector(backend, spec.tiling) if self.mode in ("tiled", "roi") else None
        frames = temporal_frames_for(backend, spec.temporal_frames)
        #: The backend reads grey: the readers may decode to grey, and the running mean is of grey frames.
        self.accepts_grey = bool(getattr(getattr(backend, "info", None), "accepts_grey", False))
        self.temporal = RunningMean(frames, grey=self.accepts_grey) if frames > 1 else None
        info = getattr(backend, "info", None)
        confirm = spec.roi.confirm_frames or int(getattr(info, "confirm_frames", 1) or 1)
        self.selector = BoxSelector(spec.roi.gate_px, float(getattr(info, "continuation_score", 0.0) or 0.0), confirm)
        self.last_pass = "none"  # "direct", "full" or "roi": what the latest frame ran
        self._frames = 0

    @property
    def description(self) -> str:
        """The mode actually run, e.g. "tiled, mean of 6 frames"."""
        return self.mode if self.temporal is None else f"{self.mode}, mean of {self.temporal.frames} frames"

    def reset(self) -> None:
        """Forget the past frames and the aircraft (a new clip, a camera move)."""
        if self.temporal is not None:
            self.temporal.reset()
        self.selector.reset()
        self._frames = 0


    def _mean_frames(self) -> int | None:
        """How many of the latest frames the running mean averages: all of them, unless the followed aircraft
        moves so fast that they would smear it by more than MAX_SMEAR_PX (near the threshold it crosses 1-2 px a
        frame: the mean of 6 drew its box 5-10 % wide and 2-4 px behind, and the triangulation 20 m off; there it
        is bright, and needs no averaging)."""
        speed = self.selector.speed_px(MOTION_FRAMES)  # 0 when none is followed
        if self.temporal is None or speed <= 0.0:
            return None
        return max(1, min(self.temporal.frames, 1 + int(MAX_SMEAR_PX / speed)))

    @property
    def mean_frames(self) -> int:
        """The frames the next running mean will average (1 without one)."""
        return 1 if self.temporal is None else (self._mean_frames() or self.temporal.frames)

    def __call__(self, image: np.ndarray) -> StageResult:
        check_image(image, grey=self.accepts_grey)
        frame = image if self.temporal is None else self.temporal.push(image, self._mean_frames())
        predicted = self.selector.predict()
        if predicted is not None and not _centre_on_frame(predicted, image.shape):
            self.selector.forget()  # the aircraft has left the view: look for one, do not follow a ghost
        if self.tiled is None:
            found = self.backend(frame if isinstance(frame, np.ndarray) else frame.full())
            self.last_pass = "direct"
        else:
            hint = self.selector.predict() if self.mode == "roi" else None
            every = self.spec.roi.full_every_n_frames
            periodic = every > 0 and self._frames % every == 0
            found = self.tiled.detect(frame, hints=None if hint is None or periodic else [tuple(hint)])
            self.last_pass = self.tiled.last_pass
        self._frames += 1
        found = found.filter(~self.selector.strays(found.xywh, found.score))
        choice = self.selector.choose(found.xywh, found.score)
        if choice is not None and _cut_by_frame(found.xywh[choice], image.shape, FRAME_EDGE_MARGIN_PX):
            return StageResult(found, None, cut=True)
        return StageResult(found, choice)


#: The running mean may smear the followed aircraft by at most this (px: frames averaged x its speed a frame).
MAX_SMEAR_PX = 1.0
#: Its speed is its mean displacement over this many frames, 0 until it has been followed that long: a box centre
#: jitters by most of a pixel, so over 8 frames an aircraft at 5 NM (0.07 px a frame) read 0.3-0.5 px a frame and
#: was averaged over 3 frames instead of 6 (the demo's rendered clip); over 30 the jitter adds about 0.03.
MOTION_FRAMES = 30

#: A chosen box this close to the frame's edge is taken as cut by it: a detector's own box edges fall a few pixels
#: short of an edge that cuts the aircraft (rendered approaches leaving wsss-cam2: the contrast box stopped 3 px
#: before it, 43 px wide for a 60 px aircraft).
FRAME_EDGE_MARGIN_PX = 4.0


def _centre_on_frame(xywh: np.ndarray, shape: tuple[int, ...]) -> bool:
    height, width = shape[:2]
    return bool(-0.5 <= xywh[0] <= width - 0.5 and -0.5 <= xywh[1] <= height - 0.5)


def _cut_by_frame(xywh: np.ndarray, shape: tuple[int, ...], margin_px: float) -> bool:
    """True when the box reaches within `margin_px` of the frame's edge (pixel centres 0 .. size - 1)."""
    height, width = shape[:2]
    x, y, w, h = (float(v) for v in xywh)
    return (x - w / 2 <= -0.5 + margin_px or y - h / 2 <= -0.5 + margin_px
            or x + w / 2 >= width - 0.5 - margin_px or y + h / 2 >= height - 0.5 - margin_px)


def detection_stage(spec: DetectorSpec, camera_id: str) -> DetectionStage:
    """The detection stage of one camera, with the backend `spec` names built with that camera's settings."""
    from towerkit.detect.registry import create_detector

    return DetectionStage(create_detector(spec.backend, **spec.settings_for(camera_id)), spec)
