"""The runtime's track stage: each frame-set's per-frame position -> the causal track filter's position.

Why: the learned estimator's per-frame error is partly frame-to-frame noise and has isolated outliers; a tower
display wants the filtered track. The row keeps the estimator's own answer in raw_lat_deg / raw_lon_deg
(/ raw_h_ell_m), and `track` says what the filter did (init, tracking, coast, rejected, lost). The measurement
sigma table comes from the bundle's manifest (the training run's validation metrics per distance bin).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from towerkit.bundle.load import Bundle
from towerkit.runtime.outputs import PositionRow
from towerkit.track import DEFAULT_MEASUREMENT, Tracker, TrackerConfig, measurement_noise_from_metrics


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
    """Filters one aircraft's rows in frame order (the paper's setting: one aircraft per run)."""

    def __init__(self, bundle: Bundle, config: TrackerConfig = TrackerConfig(), notify: Callable[[str], None] = print) -> None:
        resolved, warning = bundle_tracker_config(bundle, config)
        if warning is not None:
            notify(warning)
        self.frame = bundle.runway_frame()
        self.with_height = bundle.manifest.output.with_height
        self.geoid_m = bundle.airport.geoid_undulation_m
        self.notify = notify
        self.tracker = Tracker(resolved, self.frame.touchdown_along_m, 3 if self.with_height else 2)
        self._last_t_s: float | None = None

    def _measurement(self, row: PositionRow) -> np.ndarray | None:
        if not row.located or row.along_m is None or row.cross_m is None:
            return None
        if not self.with_height:
            return np.array([row.along_m, row.cross_m])
        up = np.nan if row.h_ell_m is None else row.h_ell_m - self.frame.threshold_h_ell_m
        return np.array([row.along_m, row.cross_m, up])

    def apply(self, row: PositionRow) -> PositionRow:
        """The row with the filtered position; the estimator's position moves to the raw_* fields."""
        if self._last_t_s is not None and row.t_s < self._last_t_s:
            self.notify(f"frame {row.frame}: time {row.t_s:g} s is before the previous frame's; the track restarts")
            self.tracker.reset()
        self._last_t_s = row.t_s
        estimate = self.tracker.step(row.t_s, self._measurement(row))
        raw = {"raw_lat_deg": row.lat_deg, "raw_lon_deg": row.lon_deg,
               "raw_h_ell_m": row.h_ell_m if self.with_height else None, "track": estimate.status}
        if not estimate.has_position:
            return replace(row, **raw)
        along, cross = float(estimate.position_m[0]), float(estimate.position_m[1])
        up = float(estimate.position_m[2]) if self.with_height else 0.0
        lat, lon, h_ell = (float(np.asarray(v)) for v in self.frame.runway_to_geodetic(along, cross, up))
        height = {"h_ell_m": h_ell, "h_msl_m": h_ell - self.geoid_m} if self.with_height else {}
        return replace(row, lat_deg=lat, lon_deg=lon, along_m=along, cross_m=cross,
                       dtt_nm=float(self.frame.distance_to_touchdown_nm(along)), **height, **raw)
