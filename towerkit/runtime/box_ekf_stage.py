"""The runtime's second temporal estimator (`towerkit run --temporal box-ekf`): the box EKF (towerkit.track.box_ekf)
on every camera's box, seeded by the per-frame estimate, in place of the track filter.

Why an option and not the default: on the development seed it is the best of the temporal estimators (docs/
TRAINING.md, "Temporal estimators"), but its measurement model is the trained type's shape (the bundle's
`aircraft_shape`), so a wrong type or a detector that draws its boxes a few per cent off biases it as a wrong
wingspan biases the geometric baseline; the track filter only reads the learned estimate. Same interface as
`towerkit.runtime.tracking.TrackStage` (`apply` gives a `TrackEstimate`; the rows and derived quantities read
either alike), plus the frame-set's boxes as the estimator reads them (type input and box-scale corrections applied).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from towerkit.bundle.load import Bundle
from towerkit.camera import CameraModel
from towerkit.camera.box_projection import BoxProjector
from towerkit.detect.noise import NoiseConfig
from towerkit.errors import ModelMismatchError
from towerkit.geo import METRES_PER_NM
from towerkit.positioning import RunwayPosition
from towerkit.runtime.track_ids import TrackNumbers
from towerkit.runtime.tracking import bundle_tracker_config
from towerkit.track import TrackEstimate, TrackerConfig
from towerkit.track.box_ekf import BoxEkf, BoxEkfConfig, as_track_estimate
from towerkit.track.config import WHITE_FRACTION
from towerkit.track.derived import DerivedQuantities


class BoxEkfStage:
    """One aircraft's box EKF over the bundle's cameras, in frame order."""

    def __init__(self, bundle: Bundle, config: TrackerConfig = TrackerConfig(), notify: Callable[[str], None] = print,
                 ekf: BoxEkfConfig = BoxEkfConfig(), noise: NoiseConfig = NoiseConfig()) -> None:
        shape = bundle.manifest.aircraft_shape
        if shape is None:
            raise ModelMismatchError(
                f"{bundle.location}: the bundle carries no aircraft shape (a mixed-fleet model, or built before "
                "towerkit stored it), so the box EKF has no measurement model; rebuild it with `towerkit bundle build` "
                "from a single-type run, or use the track filter (--temporal track)")
        resolved, warning = bundle_tracker_config(bundle, config)
        if warning is not None:
            notify(warning)
        table = resolved.measurement
        assert table is not None  # bundle_tracker_config always gives one
        #: The seed's sigma: the learned estimate's validation RMS, all of it (not the white part the filter uses).
        self.seed_noise = table.scaled(1.0 / WHITE_FRACTION, f"{table.source} / {WHITE_FRACTION:g} (full RMS)")
        self.frame = bundle.runway_frame()
        models = [CameraModel.from_descriptor(bundle.camera(c), bundle.airport) for c in bundle.camera_ids]
        projector = BoxProjector.build(self.frame, models, np.asarray(shape.points_body_m, np.float64))
        self.ekf = BoxEkf(projector, self.frame.runway.course_deg, shape.pitch_deg, noise, ekf)
        self.with_height = bundle.manifest.output.with_height
        self.dims = 3 if self.with_height else 2
        self.glide_path = DerivedQuantities(self.frame, 3)
        self.notify = notify
        self._last_t_s: float | None = None
        self.numbers = TrackNumbers()
        self.track_id: int | None = None

    def apply(self, frame_index: int, t_s: float, position: RunwayPosition, boxes_px: np.ndarray | None = None,
              detected: np.ndarray | None = None) -> TrackEstimate:
        """The estimate at `t_s` from this frame-set's boxes (N, 4) / detected (N,), as the model read them, and its
        per-frame position (the seed)."""
        if boxes_px is None or detected is None:
            raise ValueError("the box EKF measures the frame-set's boxes: pass boxes_px and detected")
        if self._last_t_s is not None and t_s < self._last_t_s:
            self.notify(f"frame {frame_index}: time {t_s:g} s is before the previous frame's; the track restarts")
            self.ekf.reset()
        self._last_t_s = t_s
        seed = position.runway_m if position.located else None
        along = float(seed[0]) if seed is not None else self.frame.touchdown_along_m - 5.0 * METRES_PER_NM
        # one camera's estimate is trusted as the one-view validation table says (when the model has one)
        sigma = self.seed_noise.sigma_m(abs(self.frame.touchdown_along_m - along) / METRES_PER_NM, 2,
                                        len(position.cameras_used) or None)
        if seed is not None and self.with_height and np.isfinite(seed[2]):
            start_up = float(seed[2])
        else:
            start_up = self.glide_path.glide_path_up_m(along, float(seed[1]) if seed is not None else 0.0)
        estimate = self.ekf.step(t_s, np.asarray(boxes_px, np.float64), np.asarray(detected, bool),
                                 None if seed is None else seed[:2], sigma, start_up)
        tracked = as_track_estimate(estimate, t_s, self.dims)
        self.track_id = self.numbers.number(tracked.status)
        return tracked


__all__ = ["BoxEkfStage"]
