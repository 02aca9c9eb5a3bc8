"""`motion`: moving objects against a fixed camera's background, by OpenCV's MOG2 background subtractor.

Each frame updates a per-pixel Gaussian-mixture background model; pixels far from it are foreground. The mask is
opened (drops single noisy pixels) and dilated (joins an aircraft's fragments), and every external contour of at
least `min_area_px` becomes a box (pixel extent, docs/CONVENTIONS.md convention: centre of the top-left pixel is (0, 0)).
The score is the blob's foreground fill ratio. Nothing is reported during the first `warmup_frames` frames, while
the model learns the background. Limits: an aircraft that barely moves in the image (far out, flying straight at
the camera) fades into the background; camera shake shows up as motion. Use one instance per video stream.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.detect import Detections, DetectorInfo, check_image

__all__ = ["MotionDetector", "MotionSettings", "create"]


class MotionSettings(BaseModel):
    """Settings of the motion detector."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    history: int = Field(300, ge=2)  # frames the background model remembers
    var_threshold: float = Field(16.0, gt=0)  # squared Mahalanobis distance that makes a pixel foreground
    learning_rate: float = Field(-1.0, le=1.0)  # -1: OpenCV's automatic rate (1 / history)
    warmup_frames: int = Field(5, ge=0)
    min_area_px: int = Field(2, ge=1)
    max_size_px: float = Field(400.0, gt=0)
    open_px: int = Field(1, ge=0)  # opening kernel half-size (0: none)
    dilate_px: int = Field(1, ge=0)
    class_id: int = 4


class MotionDetector:
    """Stateful `image -> Detections` (the background model lives in the instance)."""

    def __init__(self, settings: MotionSettings) -> None:
        import cv2

        self.settings = settings
        self.info = DetectorInfo(name="motion", version="0.1.0", input_size_px=None, wants_tiling=False)
        self._subtractor = cv2.createBackgroundSubtractorMOG2(
            history=settings.history, varThreshold=settings.var_threshold, detectShadows=False)
        self._open = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * settings.open_px + 1,) * 2)
        self._dilate = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * settings.dilate_px + 1,) * 2)
        self._frames = 0

    def __call__(self, image: np.ndarray) -> Detections:
        import cv2

        check_image(image)
        s = self.settings
        mask = self._subtractor.apply(image, learningRate=s.learning_rate)
        self._frames += 1
        if self._frames <= s.warmup_frames:
            return Detections.empty()
        if s.open_px:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open)
        if s.dilate_px:
            mask = cv2.dilate(mask, self._dilate)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        boxes, scores = [], []
        for contour in contours:
            x, y, w, h = cv2.boundingRect(contour)
            fill = float(np.count_nonzero(mask[y:y + h, x:x + w])) / (w * h)
            if w * h * fill < s.min_area_px or max(w, h) > s.max_size_px:
                continue
            boxes.append((x + (w - 1) / 2, y + (h - 1) / 2, w, h))
            scores.append(fill)
        if not boxes:
            return Detections.empty()
        return Detections(np.array(boxes, dtype=np.float64), np.array(scores), np.full(len(boxes), s.class_id))


def create(**settings: Any) -> MotionDetector:
    """Entry point `motion` (group towerkit.detectors): MotionDetector(MotionSettings(**settings))."""
    return MotionDetector(MotionSettings(**settings))


create.settings_model = MotionSettings  # type: ignore[attr-defined]  # `towerkit detectors show motion`
