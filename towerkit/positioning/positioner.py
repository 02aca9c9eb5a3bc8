"""The positioner: one frame-set's pixel boxes (any subset of the cameras) -> runway-frame metres.

Two implementations do this one job: `towerkit.train.TorchPositioner` (a run directory, torch) and
`towerkit.bundle.OnnxPositioner` (a bundle, onnxruntime, no torch). This base class holds what they share: input
checks, the camera's usable range (computed once per frame-set) and the result (`RunwayPositions`); a subclass only
runs its networks on the views to use (`_estimate_m`).

Example::

    positioner = bundle.positioner()                       # or TorchPositioner.load("runs/wsss")
    position = positioner.predict({"wsss-cam1": (1010.2, 533.0, 9.1, 3.4), "wsss-cam2": None})
    position.along_m, position.cross_m, position.cameras_used
    lat, lon, h_ell = bundle.runway_frame().runway_to_geodetic(position.along_m, position.cross_m, 0.0)
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence

import numpy as np

from towerkit.camera.usable import usable_views
from towerkit.errors import DataError, ModelMismatchError
from towerkit.positioning.box_scale import NO_SCALE, is_identity, scale_boxes
from towerkit.positioning.result import RunwayPosition, RunwayPositions

Box = Sequence[float]


class Positioner(ABC):
    """Pixel boxes in camera slots `camera_ids` (sorted) -> `RunwayPositions` (along, cross[, up] metres)."""

    #: Camera slots, sorted ids.
    camera_ids: tuple[str, ...]
    #: Each slot's minimum box width (towerkit.camera.usable); zeros: every detected view is used.
    min_box_width_px: tuple[float, ...]
    #: Whether the model regresses height (up_m) besides along and cross.
    with_height: bool
    #: The one aircraft type the model was trained on (None: a mixed fleet, or not recorded): what the type input
    #: scales boxes to (`size_scale`).
    trained_aircraft: str | None = None
    #: Type code -> (wing span, overall height) in m of the types the type input knows (a bundle carries the table).
    aircraft_sizes_m: Mapping[str, Sequence[float]] = {}

    def size_scale(self, flown: str | None) -> tuple[float, float]:
        """The (width, height) box factors for an aircraft of type `flown` (the type input, from the flight plan):
        the trained type's span and overall height over the flown type's, so its boxes are the size and shape the
        trained type's would be at the same place (docs/CONVENTIONS.md section 5). None: (1, 1), type unknown.
        ModelMismatchError when the model has no one type."""
        if flown is None:
            return 1.0, 1.0
        if self.trained_aircraft is None:
            raise ModelMismatchError(
                f"the model was trained on a mixed fleet (or records no aircraft type): it reads the aircraft's size "
                f"from the boxes and cannot take the type {flown!r}; run it without an aircraft type")
        code = str(flown).strip().upper()
        sizes = self.aircraft_sizes_m
        if code not in sizes or self.trained_aircraft not in sizes:
            raise DataError(f"unknown aircraft type {flown!r} (the model knows: {', '.join(sorted(sizes))})")
        trained, seen = sizes[self.trained_aircraft], sizes[code]
        return float(trained[0]) / float(seen[0]), float(trained[1]) / float(seen[1])
    #: Each slot's (width, height) box-scale correction (towerkit.positioning.box_scale), applied to the detected
    #: boxes before the usable range and the estimator; None: no correction.
    box_scale: tuple[tuple[float, float], ...] | None = None

    def scales(self) -> tuple[tuple[float, float], ...]:
        """Each slot's (width, height) factor ((1, 1) without a correction)."""
        return self.box_scale if self.box_scale is not None else (NO_SCALE,) * len(self.camera_ids)

    def with_box_scale(self, factors: Sequence[Sequence[float]] | None) -> "Positioner":
        """A shallow copy (same networks and sessions) that applies `factors` (one (width, height) pair per slot)
        instead of its own correction; None: none."""
        if factors is not None and len(factors) != len(self.camera_ids):
            raise DataError(f"{len(factors)} box-scale factor pairs for cameras {list(self.camera_ids)}")
        other = copy.copy(self)
        other.box_scale = None if factors is None else tuple((float(w), float(h)) for w, h in factors)
        return other

    @abstractmethod
    def _estimate_m(self, boxes_px: np.ndarray, used: np.ndarray) -> np.ndarray:
        """(B, N, 4) float32 boxes (zeros where not detected), (B, N) views to use -> (B, D) float64 metres
        (rows without any used view may hold anything; they become NaN)."""

    def usable(self, boxes_px: np.ndarray, detected: np.ndarray) -> np.ndarray:
        """(B, N) the detected views the estimator reads (each camera's usable range, towerkit.camera.usable)."""
        return usable_views(boxes_px, detected, self.min_box_width_px)

    def predict_batch(self, boxes_px: np.ndarray, detected: np.ndarray,
                      size_scale: tuple[float, float] | None = None) -> RunwayPositions:
        """(B, N, 4) pixel boxes in `camera_ids` order and (B, N) detected -> RunwayPositions (NaN rows: none).

        `size_scale` (width, height): the type input, `self.size_scale(type)`; box widths and heights are multiplied
        by it before the usable-range rule and the networks (the centre stays)."""
        boxes = np.asarray(boxes_px, dtype=np.float32)
        detected = np.array(detected, dtype=bool)  # a copy: `used` may be it, and torch wants writable arrays
        n = len(self.camera_ids)
        if boxes.ndim != 3 or boxes.shape[1:] != (n, 4) or detected.shape != boxes.shape[:2]:
            raise DataError(
                f"positioner input must be boxes (B, {n}, 4) and detected (B, {n}) for cameras "
                f"{list(self.camera_ids)}; received {boxes.shape} and {detected.shape}"
            )
        boxes = self.measured_boxes(boxes, detected, size_scale)
        used = self.usable(boxes, detected)
        runway_m = np.array(self._estimate_m(boxes, used), dtype=np.float64)
        runway_m[~used.any(axis=1)] = np.nan
        return RunwayPositions(self.camera_ids, runway_m, used)

    def measured_boxes(self, boxes_px: np.ndarray, detected: np.ndarray,
                       size_scale: tuple[float, float] | None = None) -> np.ndarray:
        """(B, N, 4) float32 boxes as the model reads them: undetected slots zeroed, widths and heights times the
        type input's `size_scale` and each camera's box-scale correction (the box EKF measures these too)."""
        boxes = np.where(np.asarray(detected, bool)[..., None], np.asarray(boxes_px, np.float32), 0.0).astype(np.float32)
        if not np.isfinite(boxes).all():
            raise DataError("detected boxes must be finite")
        if size_scale is not None:
            boxes[..., 2:4] *= np.asarray(size_scale, np.float32).reshape(2)
        if self.box_scale is not None and not is_identity(self.box_scale):
            boxes = scale_boxes(boxes, self.box_scale)
        return boxes

    def slot_boxes(self, boxes_by_camera: Mapping[str, Box | None]) -> tuple[np.ndarray, np.ndarray]:
        """One frame-set, camera id -> box (x, y, w, h) or None -> (1, N, 4) float32 boxes and (1, N) detected."""
        unknown = sorted(set(boxes_by_camera) - set(self.camera_ids))
        if unknown:
            raise ModelMismatchError(f"model has no camera {unknown} (its cameras: {list(self.camera_ids)})")
        boxes = np.zeros((1, len(self.camera_ids), 4), dtype=np.float32)
        detected = np.zeros((1, len(self.camera_ids)), dtype=bool)
        for i, camera_id in enumerate(self.camera_ids):
            box = boxes_by_camera.get(camera_id)
            if box is not None:
                boxes[0, i], detected[0, i] = box, True
        return boxes, detected

    def predict(self, boxes_by_camera: Mapping[str, Box | None]) -> RunwayPosition:
        """One frame-set: camera id -> box (x, y, w, h) in that camera's full-frame pixels, or None when missed.
        Boxes must be finite with w, h > 0; a frame-set no camera detected gives a position that is not located."""
        for camera_id, box in boxes_by_camera.items():
            if box is None:
                continue
            values = tuple(float(v) for v in box)
            if len(values) != 4 or not all(math.isfinite(v) for v in values) or values[2] <= 0 or values[3] <= 0:
                raise DataError(f"camera {camera_id}: box must be finite (x, y, w, h) with w, h > 0 (got {box})")
        return self.predict_batch(*self.slot_boxes(boxes_by_camera))[0]


def single_aircraft(code: object) -> str | None:
    """A dataset's manifest aircraft_type as the one trained type, or None (absent, or a mixed fleet)."""
    text = str(code or "").strip().upper()
    return None if not text or text == "MIXED" else text
