"""Causal track filtering of one aircraft's per-frame positions in the runway frame (pure numpy, no torch).

A Kalman filter (constant velocity or constant acceleration, white-noise process) whose measurement noise grows
with distance to touchdown as the model's own validation metrics say, with a chi-square innovation gate against
outlier frames, coasting through missed frames and re-initialisation after a gap.

Example::

    import numpy as np
    from towerkit.track import TrackerConfig, measurement_noise_from_metrics, track_positions

    noise = measurement_noise_from_metrics(run_config.metrics)      # config.json or a bundle manifest's metrics
    config = TrackerConfig(measurement=noise)
    tracked = track_positions(t_s, along_cross_m, config, frame.touchdown_along_m)
    tracked.position_m, tracked.status                              # (S, 2), (S,) "init" / "tracking" / ...
"""

from towerkit.track.config import (
    DEFAULT_MEASUREMENT,
    MeasurementNoise,
    TrackerConfig,
    measurement_noise_from_metrics,
)
from towerkit.track.tracker import STATUSES, TrackedPositions, TrackEstimate, Tracker, TrackStatus, track_positions

__all__ = [
    "DEFAULT_MEASUREMENT", "MeasurementNoise", "STATUSES", "TrackEstimate", "TrackStatus", "TrackedPositions",
    "Tracker", "TrackerConfig", "measurement_noise_from_metrics", "track_positions",
]
