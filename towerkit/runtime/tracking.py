"""The runtime's track stage: each frame-set's per-frame position -> the causal track filter's position.

Why: the learned estimator's per-frame error is partly frame-to-frame noise and has isolated outliers; a tower
display wants the filtered track. Positions go in and come out in runway-frame metres (the positioner's
`RunwayPosition` in, the filter's `TrackEstimate` out); the row keeps the estimator's own answer in raw_lat_deg /
raw_lon_deg (/ raw_h_ell_m), `track` says what the filter did (init, tracking, coast, rejected, restart, lost) and `provisional` whether
the track is still unconfirmed (M of N, towerkit.track). The
measurement sigma table comes from the bundle's manifest (the training run's validation metrics per distance bin).
"""

from __future__ import annotations

from collections.abc import Callable

from towerkit.bundle.load import Bundle
from towerkit.positioning import RunwayPosition
from towerkit.track import DEFAULT_MEASUREMENT, TrackEstimate, Tracker, TrackerConfig, measurement_noise_from_metrics
from towerkit.track.smoother import FixedLagSmoother
from towerkit.runtime.track_ids import TrackNumbers


def bundle_tracker_config(bundle: Bundle, base: TrackerConfig = TrackerConfig()) -> tuple[TrackerConfig, str | None]:
    """`base` with the bundle's sigma table (unless `base` has one), and a warning when the bundle has none."""
    if base.measurement is not None:
        return base, None
    with_height = bundle.manifest.output.with_height
    noise = measurement_noise_from_metrics(bundle.manifest.metrics, with_height=with_height)
    if noise is None:
        return base.with_measurement(DEFAULT_MEASUREMENT), (
            "the bundle's manifest has no per-bin validation metrics; the track filter uses its default sigma table")
    return base.with_measurement(noise), None


class TrackStage:
    """Filters one aircraft's positions in frame order (the paper's setting: one aircraft per run).

    With `smooth_lag_s` the same filter also feeds a fixed-lag smoother (towerkit.track.smoother): `apply` still
    returns the live estimate, and the smoothed ones collect in `released` (step time, estimate) for the smoothing
    sink (towerkit.runtime.smoothing) to write in place of the live rows."""

    def __init__(self, bundle: Bundle, config: TrackerConfig = TrackerConfig(), notify: Callable[[str], None] = print,
                 smooth_lag_s: float | None = None) -> None:
        resolved, warning = bundle_tracker_config(bundle, config)
        if warning is not None:
            notify(warning)
        runway_frame = bundle.runway_frame()
        self.notify = notify
        self.tracker = Tracker(resolved, runway_frame.touchdown_along_m, 3 if bundle.manifest.output.with_height else 2)
        self.smoother = None if smooth_lag_s is None else FixedLagSmoother(self.tracker, smooth_lag_s)
        #: Smoothed estimates not yet written, oldest first, each with the seconds of later frames of its own track
        #: it used (smoothing only).
        self.released: list[tuple[TrackEstimate, float]] = []
        self._last_t_s: float | None = None
        self.numbers = TrackNumbers()
        #: The id of the track of the latest `apply` (towerkit.runtime.track_ids); None while there is none.
        self.track_id: int | None = None

    def apply(self, frame_index: int, t_s: float, position: RunwayPosition) -> TrackEstimate:
        """The filter's estimate at `t_s` (runway metres) with this frame-set's position as the measurement."""
        if self._last_t_s is not None and t_s < self._last_t_s:
            self.notify(f"frame {frame_index}: time {t_s:g} s is before the previous frame's; the track restarts")
            self.finish()
            self.tracker.reset()
        self._last_t_s = t_s
        measured = position.runway_m if position.located else None
        if self.smoother is None:
            estimate = self.tracker.step(t_s, measured)
        else:
            estimate = self.smoother.step(t_s, measured)
            self.released.extend((e, later) for _, e, later in self.smoother.ready())
        self.track_id = self.numbers.number(estimate.status)
        return estimate

    def finish(self) -> None:
        """The end of the stream (or of a time line): every step not yet smoothed is released, smoothed over what
        there is."""
        if self.smoother is not None:
            self.released.extend((e, later) for _, e, later in self.smoother.flush())
