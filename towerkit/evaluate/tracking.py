"""The "learned + track filter" method: the reference model's per-frame positions run through the causal track filter
(towerkit.track), one test approach at a time in time order, scored on the same frames.

The paper's Table II is per frame (each frame-set alone); a tower system tracks, so this method is reported beside
it, labelled as what it is. Each frame's filtered position uses only that frame and earlier ones of its approach.
"""

from __future__ import annotations

import numpy as np

from towerkit.evaluate.accuracy import MethodResult, score
from towerkit.evaluate.samples import EvalSet
from towerkit.geo import RunwayFrame
from towerkit.track import TrackerConfig, track_positions
from towerkit.track.smoother import smooth_positions

TRACKED = "learned + track filter"


SMOOTHED_PREFIX = "learned + fixed-lag smoother"


def smoothed_name(lag_s: float) -> str:
    """The method name of the fixed-lag smoother row (its delay in the name: it is not a live method)."""
    return f"{SMOOTHED_PREFIX} ({lag_s:g} s delay)"


def is_temporal(method: str) -> bool:
    """Whether a report row reads the sequence of frames (track filter, smoother, box EKF): such rows are neither
    the per-frame reference nor a per-frame baseline in the acceptance checks."""
    from towerkit.evaluate.box_ekf import BOX_EKF

    return method in (TRACKED, BOX_EKF) or method.startswith(SMOOTHED_PREFIX)


def tracked_positions(
    frame: RunwayFrame, samples: EvalSet, learned: MethodResult, config: TrackerConfig, lag_s: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(S, D) filtered runway-frame positions (D = 3 when the model predicts height) and (S,) track status.

    Measurements are the learned predictions in runway metres, as the method gave them (NaN: none that frame); the
    filter restarts per scenario, and frames are ordered by time within each. With `lag_s` each position is the
    fixed-lag smoother's (towerkit.track.smoother: the frames up to `lag_s` later are used too)."""
    if samples.t_s is None:
        raise ValueError("the track filter needs frame times (EvalSet.t_s); the dataset's truth.csv has t_s")
    z = learned.pred_runway_m
    out = np.full(z.shape, np.nan)
    status = np.full(len(samples), "lost", dtype=object)
    for scenario in dict.fromkeys(samples.scenario_id.tolist()):
        rows = np.flatnonzero(samples.scenario_id == scenario)
        rows = rows[np.argsort(samples.t_s[rows], kind="stable")]
        if lag_s is None:
            result = track_positions(samples.t_s[rows], z[rows], config, frame.touchdown_along_m)
        else:
            result = smooth_positions(samples.t_s[rows], z[rows], config, frame.touchdown_along_m, lag_s)
        out[rows], status[rows] = result.position_m, result.status
    return out, status.astype(str)


def tracked_result(
    frame: RunwayFrame, samples: EvalSet, learned: MethodResult, config: TrackerConfig, name: str = TRACKED,
    lag_s: float | None = None,
) -> tuple[MethodResult, np.ndarray]:
    """Score the filtered (with `lag_s`: fixed-lag smoothed) positions of `learned` on `samples`; also returns the
    per-frame track status."""
    positions, status = tracked_positions(frame, samples, learned, config, lag_s)
    noise = config.measurement.source if config.measurement is not None else ""
    q = " / ".join(f"{v:g}" for v in config.process_psd)
    kind = "causal" if lag_s is None else f"fixed-lag ({lag_s:g} s) RTS smoother over the causal"
    description = (f"{kind} {config.motion.replace('_', ' ')} Kalman filter over each approach "
                   f"(q {q}, gate {config.gate_probability:g}, coast {config.max_coast_s:g} s, sigma table {noise})")
    return score(name, frame, samples, positions, description), status
