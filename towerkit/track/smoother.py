"""A fixed-lag smoother over the causal track filter: each position is given again `lag_s` seconds later, using the
frames of those seconds too (Rauch-Tung-Striebel backward pass over the filter's own steps).

Why: live, a tower display needs each frame's position now (the causal filter). For replay and analysis (incident
review, recorded approaches, accuracy studies) a few seconds of delay buy a position that also knows where the
aircraft went next: the learned estimator's drifting error is averaged from both sides. The delay is explicit:
a smoothed position is final once `lag_s` seconds of later frames have been seen (or the stream ended), and the
runtime writes it with its lag (`smooth_lag_s`).

The smoother does not change the filter: the same `Tracker` steps run (gate, coasting, restarts), and the backward
pass never crosses a track start or restart (each track segment is smoothed on its own). For step k of a segment
with filtered (x_k, P_k) and the next step's prior (x_k+1|k, P_k+1|k) through transition F:

    C_k = P_k F^T P_k+1|k^-1,   x_k|n = x_k + C_k (x_k+1|n - x_k+1|k),   P_k|n = P_k + C_k (P_k+1|n - P_k+1|k) C_k^T.

Example::

    smoother = FixedLagSmoother(Tracker(config, touchdown_along_m), lag_s=3.0)
    for t, z in measurements:
        smoother.step(t, z)                  # the live (filtered) estimate, as Tracker.step
        for index, estimate, later_s in smoother.ready():
            ...                              # step `index` (0-based), smoothed over later_s (>= lag_s) seconds
    for index, estimate, later_s in smoother.flush():
        ...                                  # the last lag_s seconds, smoothed over what there is
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from towerkit.track.config import TrackerConfig
from towerkit.track.tracker import StepRecord, TrackEstimate, TrackedPositions, Tracker


#: Step statuses whose measurement entered the filter (coasting and rejected steps carry no new information).
MEASURED = ("init", "tracking", "restart")


class Smoothed(NamedTuple):
    """One step's smoothed estimate: its 0-based step index, the estimate, and how many seconds of later
    measurements of its own track segment it used (less than the lag at the end of a stream or of a track, or
    when the track coasted)."""

    index: int
    estimate: TrackEstimate
    later_s: float


@dataclass
class _Step:
    index: int
    record: StepRecord
    segment: int
    #: Smoother gain C_k towards the next step of the same segment (None: the segment's latest step so far).
    gain: np.ndarray | None = None


class FixedLagSmoother:
    """Runs `tracker` and gives each step's estimate again, smoothed, once `lag_s` seconds of later steps exist."""

    def __init__(self, tracker: Tracker, lag_s: float) -> None:
        if not lag_s > 0.0:
            raise ValueError(f"the smoothing lag must be > 0 s (got {lag_s}); without a lag use the Tracker itself")
        self.tracker = tracker
        self.lag_s = float(lag_s)
        self._steps: deque[_Step] = deque()
        self._count = 0
        self._segment = 0

    def step(self, t_s: float, z: np.ndarray | None) -> TrackEstimate:
        """One filter step (as `Tracker.step`); its smoothed estimate comes later from `ready` or `flush`."""
        estimate = self.tracker.step(t_s, z)
        record = self.tracker.last_record
        assert record is not None
        previous = self._steps[-1] if self._steps else None
        if record.prior_x is None or previous is None or previous.record.x is None:
            self._segment += 1
        elif previous.segment == self._segment and previous.record.p is not None and record.prior_p is not None:
            f = self.tracker.transition(record.t_s - previous.record.t_s)
            previous.gain = previous.record.p @ f.T @ np.linalg.inv(record.prior_p)
        self._steps.append(_Step(self._count, record, self._segment))
        self._count += 1
        return estimate

    def ready(self) -> list[Smoothed]:
        """The steps older than `lag_s` behind the latest, smoothed over every later step of their segment (oldest
        first; each step is given once)."""
        if not self._steps:
            return []
        latest = self._steps[-1].record.t_s
        out = []
        while self._steps and self._steps[0].record.t_s <= latest - self.lag_s:
            out.append(self._pop_smoothed())
        return out

    def flush(self) -> list[Smoothed]:
        """Every step not given yet, smoothed over what there is (the end of the stream)."""
        out = []
        while self._steps:
            out.append(self._pop_smoothed())
        return out

    def _pop_smoothed(self) -> Smoothed:
        first = self._steps[0]
        x, p, last_t_s = self._backward(first)
        self._steps.popleft()
        r, d = first.record, self.tracker.dims
        if x is None or p is None:
            nan = np.full(d, np.nan)
            return Smoothed(first.index, TrackEstimate(r.t_s, nan, nan.copy(), nan.copy(), r.status), 0.0)
        estimate = TrackEstimate(r.t_s, x[:d].copy(), x[d: 2 * d].copy(), np.sqrt(np.diag(p)[:d]), r.status,
                                 r.provisional, p.copy())
        return Smoothed(first.index, estimate, last_t_s - r.t_s)

    def _backward(self, target: _Step) -> tuple[np.ndarray | None, np.ndarray | None, float]:
        """RTS from the newest step of `target`'s segment back to `target` (and that newest step's time)."""
        if target.record.x is None:
            return None, None, target.record.t_s
        chain = []
        for step in self._steps:  # the target is the oldest kept step; its segment runs contiguously after it
            if step.segment != target.segment:
                break
            chain.append(step)
        x, p = chain[-1].record.x, chain[-1].record.p
        assert x is not None and p is not None
        for k in range(len(chain) - 2, -1, -1):
            step, after = chain[k], chain[k + 1].record
            assert step.gain is not None and after.prior_x is not None and after.prior_p is not None
            assert step.record.x is not None and step.record.p is not None
            c = step.gain
            x = step.record.x + c @ (x - after.prior_x)
            p = step.record.p + c @ (p - after.prior_p) @ c.T
        measured = [s.record.t_s for s in chain if s.record.status in MEASURED]
        return x, p, max(measured[-1] if measured else target.record.t_s, target.record.t_s)


def smooth_positions(t_s: np.ndarray, positions_m: np.ndarray, config: TrackerConfig, touchdown_along_m: float,
                     lag_s: float) -> TrackedPositions:
    """`track_positions` with a fixed-lag smoother: each frame's position from the frames up to `lag_s` after it."""
    times = np.asarray(t_s, np.float64)
    z = np.asarray(positions_m, np.float64)
    if z.ndim != 2 or z.shape[0] != times.shape[0]:
        raise ValueError(f"positions {z.shape} must be (S, D) for {times.shape[0]} times")
    if np.any(np.diff(times) < 0):
        raise ValueError("times must be non-decreasing (one aircraft's frames in time order)")
    smoother = FixedLagSmoother(Tracker(config, touchdown_along_m, z.shape[1]), lag_s)
    out = np.full(z.shape, np.nan)
    status = np.empty(len(times), dtype=object)
    provisional = np.zeros(len(times), dtype=bool)

    def take(items: list[Smoothed]) -> None:
        for index, estimate, _ in items:
            out[index], status[index], provisional[index] = estimate.position_m, estimate.status, estimate.provisional

    for t, row in zip(times, z):
        smoother.step(t, row)
        take(smoother.ready())
    take(smoother.flush())
    return TrackedPositions(out, status.astype(str), provisional)
