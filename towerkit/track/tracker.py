"""A causal track filter for one aircraft: per-frame runway-frame positions in time order -> filtered positions.

Why: the learned estimator sees one frame-set at a time, and the detector noise behind its error is independent
from frame to frame (30 fps), so a filter over time removes much of the scatter; the error's heavy tail (isolated
frames hundreds of metres off) is cut by the innovation gate instead of being averaged in. Each step uses only
that frame and earlier ones, so the same filter runs live (`Tracker.step`) and in evaluation (`track_positions`).

Per step: predict to the frame's time; drop the track when no measurement was accepted for `max_coast_s`; then
- no track, a measurement: start one at it ("init"); it is *provisional* until M of its first N measurements
  (`confirm_hits` of `confirm_window`) passed its gate;
- no measurement: report the prediction ("coast"); no track and no measurement: no position ("lost"); a
  provisional track's miss counts against its M of N, and once M is out of reach it is dropped ("lost"): a lone
  false detection (after the aircraft has left the view, say) is not coasted on for `max_coast_s`;
- a measurement outside the chi-square gate: ignore it, report the prediction ("rejected");
- otherwise the Kalman update ("tracking");
- "restart": a provisional track that can no longer reach M of N, or `restart_after_rejected` rejected
  measurements in a row that agree with each other (a fresh filter replayed over them accepts them all): the
  track is rebuilt from those measurements. So one wild first estimate costs a few provisional frames, not the
  seconds until the track coasts out, and a filter locked on a wrong trajectory lets go.
Measurement noise comes from the sigma table at the predicted distance to touchdown.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from towerkit.geo import METRES_PER_NM
from towerkit.track.config import TrackerConfig
from towerkit.track.kalman import chi2_quantile, innovation, measurement_matrix, motion_model, predict, update

TrackStatus = Literal["init", "tracking", "coast", "rejected", "restart", "lost"]
STATUSES: tuple[str, ...] = ("init", "tracking", "coast", "rejected", "restart", "lost")


@dataclass(frozen=True)
class TrackEstimate:
    """The filter's output at one time: position (D,) m, velocity (D,) m/s, one-sigma of the position (D,) m
    (all NaN when `status` is "lost")."""

    t_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    sigma_m: np.ndarray
    status: TrackStatus
    #: The track is not confirmed yet (fewer than M of its first N measurements agreed with it).
    provisional: bool = False
    #: The whole state's covariance (the filter's layout: positions, velocities[, accelerations]); None when lost.
    covariance: np.ndarray | None = None

    @property
    def has_position(self) -> bool:
        return self.status != "lost"


@dataclass(frozen=True)
class StepRecord:
    """What one `Tracker.step` did to the state, for a smoother running backwards over the steps (towerkit.track.
    smoother): the prior (the previous step's state predicted to this time; None when this step started a new
    track: init or restart) and the posterior (None when "lost")."""

    t_s: float
    x: np.ndarray | None
    p: np.ndarray | None
    prior_x: np.ndarray | None
    prior_p: np.ndarray | None
    status: "TrackStatus"
    provisional: bool


@dataclass(frozen=True)
class _State:
    x: np.ndarray
    p: np.ndarray
    t_s: float
    accepted_t_s: float
    hits: int = 1  # measurements accepted since the track started (the first included)
    seen: int = 1  # measurements offered since the track started
    confirmed: bool = False


class Tracker:
    """Streaming filter over (t_s, along, cross[, up]) measurements of one aircraft (`dims` = 2 or 3)."""

    def __init__(self, config: TrackerConfig, touchdown_along_m: float, dims: int = 2) -> None:
        if config.measurement is None:
            raise ValueError("TrackerConfig.measurement is None: resolve it first (measurement_noise_from_metrics)")
        if dims not in (2, 3):
            raise ValueError(f"dims must be 2 (along, cross) or 3 (with up), got {dims}")
        self.config = config
        self.dims = dims
        self.touchdown_along_m = float(touchdown_along_m)
        self.order = 2 if config.motion == "constant_velocity" else 3
        self._h = measurement_matrix(dims, self.order)
        self._gate = chi2_quantile(config.gate_probability, dims)
        self._psd = config.process_psd[:dims]
        self._state: _State | None = None
        self._rejected: list[tuple[float, np.ndarray]] = []
        #: The latest step's state change (for smoothers); None before the first step.
        self.last_record: StepRecord | None = None

    def reset(self) -> None:
        self._state = None
        self._rejected = []
        self.last_record = None

    def transition(self, dt_s: float) -> np.ndarray:
        """The state transition matrix of a step of `dt_s` seconds (the motion model the filter predicts with)."""
        return motion_model(dt_s, self.order, self._psd)[0]

    def _r(self, along_m: float) -> np.ndarray:
        dtt = abs(self.touchdown_along_m - along_m) / METRES_PER_NM
        assert self.config.measurement is not None
        return np.diag(self.config.measurement.sigma_m(dtt, self.dims) ** 2)

    def _start(self, t_s: float, z: np.ndarray) -> _State:
        c, d = self.config, self.dims
        x = np.zeros(d * self.order)
        x[:d] = z
        x[d : 2 * d] = c.initial_velocity_mps[:d]
        variances = [np.diag(self._r(float(z[0]))), np.square(c.initial_velocity_sigma_mps[:d])]
        if self.order == 3:
            variances.append(np.full(d, c.initial_accel_sigma_mps2**2))
        return _State(x, np.diag(np.concatenate(variances)), t_s, t_s, confirmed=self.config.confirm_hits <= 1)

    def _predicted(self, state: _State, t_s: float) -> _State:
        f, q = motion_model(t_s - state.t_s, self.order, self._psd)
        x, p = predict(state.x, state.p, f, q)
        return _State(x, p, t_s, state.accepted_t_s, state.hits, state.seen, state.confirmed)

    def _gated(self, state: _State, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(y, s, r, distance2) when `z` passes the gate of the (predicted) `state`, else None."""
        r = self._r(float(state.x[0]))
        y, s, distance2 = innovation(state.x, state.p, self._h, z, r)
        return None if distance2 > self._gate else (y, s, r, distance2)

    def _accept(self, state: _State, t_s: float, gated: tuple) -> _State:
        y, s, r, _ = gated
        x, p = update(state.x, state.p, self._h, y, s, r)
        hits = state.hits + 1
        return _State(x, p, t_s, t_s, hits, state.seen, state.confirmed or hits >= self.config.confirm_hits)

    def _replay(self, measurements: list[tuple[float, np.ndarray]]) -> _State | None:
        """A track started at the first of `measurements` and updated with the rest, if it accepts them all."""
        t0, z0 = measurements[0]
        state = self._start(t0, z0)
        for t_s, z in measurements[1:]:
            state = self._predicted(state, t_s)
            state = replace(state, seen=state.seen + 1)
            gated = self._gated(state, z)
            if gated is None:
                return None
            state = self._accept(state, t_s, gated)
        return state

    def _estimate(self, t_s: float, state: _State | None, status: TrackStatus) -> TrackEstimate:
        d = self.dims
        if state is None:
            nan = np.full(d, np.nan)
            return TrackEstimate(t_s, nan, nan.copy(), nan.copy(), status)
        return TrackEstimate(t_s, state.x[:d].copy(), state.x[d : 2 * d].copy(), np.sqrt(np.diag(state.p)[:d]), status,
                             not state.confirmed, state.p.copy())

    def step(self, t_s: float, z: np.ndarray | None) -> TrackEstimate:
        """Advance to `t_s` (>= the last step's time) with measurement `z` (D,) or None / non-finite (none)."""
        t_s = float(t_s)
        measured = None if z is None else np.asarray(z, np.float64).reshape(-1)[: self.dims]
        if measured is not None and (measured.shape != (self.dims,) or not np.isfinite(measured).all()):
            measured = None
        state = self._state
        if state is not None:
            state = self._predicted(state, t_s)
            if t_s - state.accepted_t_s > self.config.max_coast_s:
                state, self._rejected = None, []
        prior = state
        status: TrackStatus
        if state is None:
            if measured is None:
                self._state = None
                self.last_record = StepRecord(t_s, None, None, None, None, "lost", False)
                return self._estimate(t_s, None, "lost")
            state, status = self._start(t_s, measured), "init"
        elif measured is None:
            status = "coast"
            if not state.confirmed:  # a miss counts against M of N: a lone false detection is not coasted on
                state = replace(state, seen=state.seen + 1)
                if state.seen - state.hits > self.config.confirm_window - self.config.confirm_hits:
                    self._state, self._rejected = None, []
                    self.last_record = StepRecord(t_s, None, None, None, None, "lost", False)
                    return self._estimate(t_s, None, "lost")
        else:
            state = replace(state, seen=state.seen + 1)
            gated = self._gated(state, measured)
            if gated is not None:
                state, status, self._rejected = self._accept(state, t_s, gated), "tracking", []
            else:
                status = "rejected"
                self._rejected.append((t_s, measured))
                state, restarted = self._restart(state)
                if restarted:
                    status = "restart"
        self._state = state
        continued = prior is not None and status not in ("init", "restart")
        self.last_record = StepRecord(t_s, state.x, state.p, prior.x if continued and prior is not None else None,
                                      prior.p if continued and prior is not None else None, status, not state.confirmed)
        return self._estimate(t_s, state, status)

    def _restart(self, state: _State) -> tuple[_State, bool]:
        """After a rejection: rebuild the track from the rejected measurements when M of N is out of reach for
        a provisional track, or when `restart_after_rejected` of them in a row agree with each other."""
        c = self.config
        if not state.confirmed and state.seen - state.hits > c.confirm_window - c.confirm_hits:
            rebuilt = self._replay(self._rejected)
            if rebuilt is None:  # they disagree too: start again from the latest one alone
                rebuilt = self._start(*self._rejected[-1])
            self._rejected = []
            return rebuilt, True
        if len(self._rejected) >= c.restart_after_rejected:
            window = self._rejected[-c.restart_after_rejected:]
            self._rejected = window[1:]  # slide: the oldest can never be part of an agreeing window again
            rebuilt = self._replay(window)
            if rebuilt is not None:
                self._rejected = []
                return rebuilt, True
        return state, False


@dataclass(frozen=True)
class TrackedPositions:
    """`track_positions` output: (S, D) filtered positions (NaN where "lost"), (S,) status strings, (S,) provisional."""

    position_m: np.ndarray
    status: np.ndarray
    provisional: np.ndarray | None = None

    def counts(self) -> dict[str, int]:
        return {s: int((self.status == s).sum()) for s in STATUSES}


def track_positions(t_s: np.ndarray, positions_m: np.ndarray, config: TrackerConfig, touchdown_along_m: float) -> TrackedPositions:
    """Filter one aircraft's measurements (S,) times, (S, D) runway-frame positions (NaN rows: none) in time order."""
    times = np.asarray(t_s, np.float64)
    z = np.asarray(positions_m, np.float64)
    if z.ndim != 2 or z.shape[0] != times.shape[0]:
        raise ValueError(f"positions {z.shape} must be (S, D) for {times.shape[0]} times")
    if np.any(np.diff(times) < 0):
        raise ValueError("times must be non-decreasing (one aircraft's frames in time order)")
    tracker = Tracker(config, touchdown_along_m, z.shape[1])
    out = np.full(z.shape, np.nan)
    status = np.empty(len(times), dtype=object)
    provisional = np.zeros(len(times), dtype=bool)
    for i, (t, row) in enumerate(zip(times, z)):
        estimate = tracker.step(t, row)
        out[i], status[i], provisional[i] = estimate.position_m, estimate.status, estimate.provisional
    return TrackedPositions(out, status.astype(str), provisional)
