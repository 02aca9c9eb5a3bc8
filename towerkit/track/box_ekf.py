"""A temporal estimator that measures the boxes themselves: an extended Kalman filter whose measurement model is
the camera projection of the aircraft and whose motion model is a coordinated turn, seeded by the learned
per-frame estimate.

Why a second temporal estimator: the track filter (towerkit.track.tracker) smooths the learned per-frame
positions, so it inherits their drifting bias; this filter instead compares every detected box (centre, width,
height, every camera) with the box the aircraft would show from the predicted state, through the real camera model
and the type's shape (towerkit.camera.box_projection.BoxProjector: the geometric baseline's forward model), so the
sequence of boxes (growth, drift, the aspect change in a bank) informs the state directly. The learned estimate
only starts (and, when it persistently disagrees, restarts) the track.

Iterated update (`BoxEkfConfig.max_iterations`, `iterate_above_m`): a track starts where the learned estimate puts
it, and at 10 NM a fleet model's estimate can be kilometres off. One linear update from there stops short (the
boxes' Jacobian at the wrong range) and its covariance claims a precision it does not have, so the next boxes are
gated out and the filter explains what is left with a wrong speed (development tracks seeded 1-2 km off were
lost that way: docs/TRAINING.md, "Track starts far off"). While an update moves the position more than `iterate_above_m`, the update is repeated from the same
prior, relinearised at the new estimate (Gauss-Newton on the frame's posterior, the iterated EKF); a tracking
update moves the position centimetres to metres, so only starts, restarts and long coasts pay for it.

State x = (along, cross, up, ground speed V, course chi relative to the runway course (+ to the right), turn
rate omega, vertical speed), runway frame. Motion: the exact coordinated-turn step
    along += V / omega (sin(chi + omega dt) - sin chi),  cross += V / omega (cos chi - cos(chi + omega dt)),
    chi += omega dt,  up += vz dt
(straight-line limit for omega -> 0), white noise on V, omega and vz (and a small random walk on position for what
the model leaves out: crab, wind, shape). The box is predicted at heading = course + chi (no crab: a tower does not
know the wind aloft), the approach pitch, and the bank of a coordinated turn, atan(V omega / g). Measurement noise is
the detector noise model (centre sigma, size sigma + fraction of the size). The Jacobian of the boxes is taken with
respect to position only (attitude held at the prediction: its effect on a box is second order against position).

Size state (`BoxEkfConfig.size_state`, issue 17 item 4): a tower told nothing about the type does not know the
aircraft's size, and one box's width is range times size. With it the state gains lambda = the log of a uniform
scale of the projector's hull (span, length and height together), constant over the approach (random walk
`size_psd`), started at `size_prior_log` +- `size_prior_sigma` (the fleet mix's log-span mean and spread relative to
the hull's type); the boxes are predicted from the hull scaled by exp(lambda). Two cameras fix the range by
triangulation, so the filter learns the size over the seconds both see the aircraft and then reads range from
one camera's width too. The shape (the hull's proportions, pitch) stays the hull type's, unless `size_axes` is
"span-height": then two states scale the hull, one its horizontal extents (body x and y: length and span) and one
its vertical (body z: height), with a joint prior (the fleet's log span and log height: means, sigmas and their
correlation), so a narrow-body hull can take a wide-body's flatter proportions.

Hull bank (`HullBank`): scaled, a hull keeps its shape (where its wing tips, engines and fin sit relative to its
reference point), and a narrow-body's shape read as a wide-body's puts the range a few metres off near the runway.
The bank runs one filter per hull (a tower's fleet's shapes, each with its size state) on the same frames and
outputs the one whose boxes it has explained best (the summed box log-likelihoods plus a log prior).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.camera.box_projection import JACOBIAN_STEPS_M, Attitude, BoxProjector
from towerkit.track.kalman import chi2_quantile
from towerkit.track.tracker import TrackEstimate, TrackStatus

G_MPS2 = 9.80665
#: Forward-difference step of the log size for the measurement Jacobian (the box size is linear in it).
SIZE_STEP = 1e-3
PositiveFloat = Annotated[float, Field(gt=0.0)]


class BoxNoise(Protocol):
    """The detector noise the measurement model assumes (towerkit.detect.noise.NoiseConfig has these): centre sigma,
    and size sigma as a floor plus a fraction of the size, in pixels."""

    @property
    def centre_sigma_px(self) -> float: ...

    @property
    def size_sigma_px(self) -> float: ...

    @property
    def size_sigma_frac(self) -> float: ...


class BoxEkfConfig(BaseModel):
    """Noise densities, gate and restart rules of the box EKF (defaults chosen on the development seed)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: White-noise spectral densities: ground-speed change (m^2/s^3), turn-rate change (rad^2/s^3), vertical-speed
    #: change (m^2/s^3), and the position random walk (m^2/s) for what the motion model leaves out.
    speed_psd: PositiveFloat = 0.5
    turn_psd: PositiveFloat = 1e-5
    vertical_psd: PositiveFloat = 0.05
    position_psd: PositiveFloat = 0.5
    #: Chi-square gate on the stacked box innovation (4 values per detecting camera).
    gate_probability: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.9999
    #: Without an accepted frame for longer than this the track is dropped and the next seed starts a new one.
    max_coast_s: PositiveFloat = 2.0
    #: Restart at the learned estimate when it lies more than `reseed_sigma` combined sigmas from the track for
    #: `reseed_frames` frames in a row (the filter locked onto a wrong solution).
    reseed_sigma: PositiveFloat = 6.0
    reseed_frames: Annotated[int, Field(ge=1, le=1000)] = 30
    #: Iterated update: while an update moves the position more than `iterate_above_m`, relinearise at the new
    #: estimate and update the same prior again, at most `max_iterations` linearisations (1: the plain EKF).
    iterate_above_m: PositiveFloat = 25.0
    max_iterations: Annotated[int, Field(ge=1, le=50)] = 6
    #: Start: the seed's position sigma is the learned estimate's (given per frame); the rest of the state's prior.
    initial_up_sigma_m: PositiveFloat = 100.0
    initial_speed_mps: float = 75.0
    initial_speed_sigma_mps: PositiveFloat = 15.0
    initial_course_sigma_deg: PositiveFloat = 10.0
    initial_turn_sigma_deg_s: PositiveFloat = 1.5
    initial_vertical_sigma_mps: PositiveFloat = 3.0
    #: Estimate the aircraft's size: an eighth state, the log scale of the hull (see the module docstring).
    size_state: bool = False
    #: Its prior at every track start: mean log(size / hull's size) and one-sigma (the fleet mix's log-span spread).
    size_prior_log: float = 0.0
    size_prior_sigma: PositiveFloat = 0.30
    #: Random-walk density of the log size (1/s). An airframe's size is constant; the only change a box shows is
    #: how the hull's proportions fit another type's from a slowly changing aspect. 1e-7 lets it drift 0.5 % over a
    #: 300 s approach (sqrt(3e-5)), small against the prior and the per-frame size information.
    size_psd: PositiveFloat = 1e-7
    #: "uniform": one scale of the whole hull; "span-height": a second state scales the hull's height (body z) apart
    #: from its length and span, prior `size_height_prior_log` +- `size_height_prior_sigma`, correlation
    #: `size_prior_correlation` with the span state.
    size_axes: Literal["uniform", "span-height"] = "uniform"
    size_height_prior_log: float = 0.0
    size_height_prior_sigma: PositiveFloat = 0.30
    size_prior_correlation: Annotated[float, Field(gt=-1.0, lt=1.0)] = 0.0


@dataclass(frozen=True)
class BoxEkfEstimate:
    """One step's output: position (3,) m (NaN when lost), its one-sigma (3,), status (init, tracking, coast,
    rejected, reseed, lost), and the full state (7,; 8, with the log size) and covariance (None when lost)."""

    position_m: np.ndarray
    sigma_m: np.ndarray
    status: str
    state: np.ndarray | None = None
    covariance: np.ndarray | None = None
    #: This step's box log-likelihood under the prediction, log N(y; 0, S) with the normalised innovation capped at
    #: the gate (a rejected frame counts as one at the gate); None when no box was compared (init, coast, reseed,
    #: lost). A bank of filters with different hulls compares its members by it (HullBank).
    log_likelihood: float | None = None

    @property
    def size_scale(self) -> float | None:
        """exp(log size) of a filter with the size state: the aircraft's size (span) over the hull's (None without)."""
        return None if self.state is None or len(self.state) < 8 else float(np.exp(self.state[7]))

    @property
    def height_scale(self) -> float | None:
        """The height's scale over the hull's ("span-height" size state; the uniform one: the size scale)."""
        return None if self.state is None or len(self.state) < 8 else float(np.exp(self.state[-1]))


#: The box EKF's statuses as the track filter's (`reseed` is its `restart`: a new track at the learned estimate).
STATUS_AS_TRACK: dict[str, TrackStatus] = {"init": "init", "tracking": "tracking", "coast": "coast",
                                           "rejected": "rejected", "reseed": "restart", "lost": "lost"}


def as_track_estimate(estimate: BoxEkfEstimate, t_s: float, dims: int) -> TrackEstimate:
    """The estimate in the track filter's terms (position and velocity in the first `dims` runway axes, the
    covariance of (positions, velocities) by linearising V cos chi, V sin chi), so the runtime's rows and derived
    quantities read either estimator alike."""
    status = STATUS_AS_TRACK[estimate.status]
    if estimate.state is None or estimate.covariance is None:
        nan = np.full(dims, np.nan)
        return TrackEstimate(t_s, nan, nan.copy(), nan.copy(), status)
    _, _, _, v, chi, _, vz = estimate.state[:7]
    velocity = np.array([v * math.cos(chi), v * math.sin(chi), vz])
    jac = np.zeros((6, len(estimate.state)))
    jac[0, 0] = jac[1, 1] = jac[2, 2] = 1.0
    jac[3, 3], jac[3, 4] = math.cos(chi), -v * math.sin(chi)
    jac[4, 3], jac[4, 4] = math.sin(chi), v * math.cos(chi)
    jac[5, 6] = 1.0
    full = jac @ estimate.covariance @ jac.T
    keep = np.r_[0:dims, 3:3 + dims]
    return TrackEstimate(t_s, estimate.position_m[:dims].copy(), velocity[:dims], estimate.sigma_m[:dims].copy(),
                         status, covariance=full[np.ix_(keep, keep)])


def coordinated_turn(x: np.ndarray, dt_s: float) -> np.ndarray:
    """The state `dt_s` seconds later under the coordinated-turn model (no noise; a log size, x[7], is constant)."""
    a, c, u, v, chi, omega, vz = x[:7]
    out = x.copy()
    if abs(omega) < 1e-7:
        out[0], out[1] = a + v * dt_s * math.cos(chi), c + v * dt_s * math.sin(chi)
    else:
        out[0] = a + v / omega * (math.sin(chi + omega * dt_s) - math.sin(chi))
        out[1] = c + v / omega * (math.cos(chi) - math.cos(chi + omega * dt_s))
    out[2] = u + vz * dt_s
    out[4] = chi + omega * dt_s
    return out


def _transition_jacobian(x: np.ndarray, dt_s: float) -> np.ndarray:
    """d coordinated_turn / d x by central differences (the closed form has a removable singularity at omega 0)."""
    steps = np.array([1.0, 1.0, 1.0, 1e-3, 1e-6, 1e-6, 1e-3, 1e-3, 1e-3])[: len(x)]
    jac = np.empty((len(x), len(x)))
    for i, step in enumerate(steps):
        plus, minus = x.copy(), x.copy()
        plus[i] += step
        minus[i] -= step
        jac[:, i] = (coordinated_turn(plus, dt_s) - coordinated_turn(minus, dt_s)) / (2.0 * step)
    return jac


class BoxEkf:
    """Streaming box EKF of one aircraft over the cameras of `projector` (slots in its camera order)."""

    def __init__(self, projector: BoxProjector, course_deg: float, pitch_deg: float, noise: BoxNoise,
                 config: BoxEkfConfig = BoxEkfConfig()) -> None:
        self.projector = projector
        self.course_deg = float(course_deg)
        self.pitch_deg = float(pitch_deg)
        self.noise = noise
        self.config = config
        self._x: np.ndarray | None = None
        self._p: np.ndarray | None = None
        self._t: float | None = None
        self._accepted_t: float | None = None
        self._disagree = 0
        self._gates: dict[int, float] = {}
        self._log_likelihood: float | None = None
        self._sizes = 0 if not config.size_state else (2 if config.size_axes == "span-height" else 1)
        self._n = 7 + self._sizes
        self._scaled: tuple[tuple[float, ...], BoxProjector] | None = None

    def reset(self) -> None:
        self._x = self._p = self._t = self._accepted_t = None
        self._disagree = 0

    def attitude(self, x: np.ndarray, n: int = 1) -> Attitude:
        bank = math.degrees(math.atan(x[3] * x[5] / G_MPS2))
        return Attitude.constant(n, self.course_deg + math.degrees(x[4]), self.pitch_deg, bank)

    def _process_noise(self, dt: float) -> np.ndarray:
        c = self.config
        q = np.zeros((self._n, self._n))
        q[0, 0] = q[1, 1] = q[2, 2] = c.position_psd * dt
        q[3, 3] = c.speed_psd * dt
        q[4, 4], q[4, 5], q[5, 4], q[5, 5] = (c.turn_psd * dt**3 / 3.0, c.turn_psd * dt**2 / 2.0,
                                              c.turn_psd * dt**2 / 2.0, c.turn_psd * dt)
        q[6, 6] = c.vertical_psd * dt
        for k in range(7, self._n):
            q[k, k] = c.size_psd * dt
        return q

    def _seed(self, seed_m: np.ndarray, seed_sigma_m: np.ndarray, up_m: float) -> None:
        c = self.config
        mean = [seed_m[0], seed_m[1], up_m, c.initial_speed_mps, 0.0, 0.0, 0.0]
        sigma = [seed_sigma_m[0], seed_sigma_m[1], c.initial_up_sigma_m, c.initial_speed_sigma_mps,
                 math.radians(c.initial_course_sigma_deg), math.radians(c.initial_turn_sigma_deg_s),
                 c.initial_vertical_sigma_mps]
        if self._sizes:  # a new track knows only the fleet's size spread
            mean.append(c.size_prior_log)
            sigma.append(c.size_prior_sigma)
        if self._sizes == 2:
            mean.append(c.size_height_prior_log)
            sigma.append(c.size_height_prior_sigma)
        self._x = np.array(mean, np.float64)
        self._p = np.diag(np.square(np.asarray(sigma, np.float64)))
        if self._sizes == 2:
            self._p[7, 8] = self._p[8, 7] = c.size_prior_correlation * c.size_prior_sigma * c.size_height_prior_sigma
        self._disagree = 0

    def _estimate(self, status: str) -> BoxEkfEstimate:
        if self._x is None or self._p is None:
            nan = np.full(3, np.nan)
            return BoxEkfEstimate(nan, nan.copy(), status)
        return BoxEkfEstimate(self._x[:3].copy(), np.sqrt(np.diag(self._p)[:3]), status, self._x.copy(), self._p.copy(),
                              self._log_likelihood if status in ("tracking", "rejected") else None)

    def step(self, t_s: float, boxes_px: np.ndarray, detected: np.ndarray, seed_m: np.ndarray | None,
             seed_sigma_m: np.ndarray, seed_up_m: float) -> BoxEkfEstimate:
        """Advance to `t_s` with this frame's boxes (N, 4) / detected (N,) and the learned estimate `seed_m`
        (along, cross; None or NaN: none) with its sigma (2,); `seed_up_m` is the height a new track starts at."""
        seed = None if seed_m is None or not np.isfinite(seed_m[:2]).all() else np.asarray(seed_m[:2], np.float64)
        if self._x is not None and self._p is not None and self._t is not None:
            dt = t_s - self._t
            f = _transition_jacobian(self._x, dt)
            self._x = coordinated_turn(self._x, dt)
            self._p = f @ self._p @ f.T + self._process_noise(dt)
            if self._accepted_t is not None and t_s - self._accepted_t > self.config.max_coast_s:
                self.reset()
        self._t = t_s
        if self._x is None:
            if seed is None:
                return self._estimate("lost")
            self._seed(seed, seed_sigma_m, seed_up_m)
            self._t = self._accepted_t = t_s
            return self._estimate("init")
        if seed is not None and self._disagrees(seed, seed_sigma_m):
            self._disagree += 1
            if self._disagree >= self.config.reseed_frames:
                self._seed(seed, seed_sigma_m, float(self._x[2]))
                self._accepted_t = t_s
                return self._estimate("reseed")
        elif seed is not None:
            self._disagree = 0
        seen = np.flatnonzero(np.asarray(detected, bool))
        if seen.size == 0:
            return self._estimate("coast")
        status = self._update(boxes_px, seen)
        if status == "tracking":
            self._accepted_t = t_s
        return self._estimate(status)

    def _gate(self, dof: int) -> float:
        if dof not in self._gates:
            self._gates[dof] = chi2_quantile(self.config.gate_probability, dof)
        return self._gates[dof]

    def _disagrees(self, seed: np.ndarray, seed_sigma_m: np.ndarray) -> bool:
        assert self._x is not None and self._p is not None
        gap = seed - self._x[:2]
        spread = np.diag(self._p)[:2] + np.square(seed_sigma_m[:2])
        return bool(np.sum(gap * gap / spread) > self.config.reseed_sigma**2)

    def _axis_scales(self, log_scales: np.ndarray) -> np.ndarray:
        """(3,) factors on body x, y, z of the size states' log scales (uniform: one; span-height: x, y and z)."""
        if len(log_scales) == 1:
            return np.full(3, math.exp(float(log_scales[0])))
        return np.exp(np.array([log_scales[0], log_scales[0], log_scales[1]], np.float64))

    def _projector(self, log_scales: np.ndarray, cache: bool = True) -> BoxProjector:
        """The projector of the hull scaled by the size states (the last one kept: one build per step)."""
        key = tuple(float(v) for v in log_scales)
        if not cache or self._scaled is None or self._scaled[0] != key:
            points = self.projector.points_body * self._axis_scales(np.asarray(log_scales, np.float64))[None, :]
            built = BoxProjector(self.projector.frame, self.projector.cameras, points)
            if not cache:
                return built
            self._scaled = (key, built)
        return self._scaled[1]

    def _linearise(self, x: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The boxes of the `seen` cameras predicted at state `x` (n, 4) and their Jacobian (4 n, state size), or
        None where a box cannot be predicted (behind a camera, off every ray)."""
        n = self._n
        projector = self.projector if n == 7 else self._projector(x[7:])
        # the box at the prediction and at a step along each axis, in one projection call (forward differences)
        positions = x[None, :3] + np.vstack([np.zeros(3), np.diag(JACOBIAN_STEPS_M)])
        boxes = projector.project(positions, self.attitude(x, 4)).boxes[:, seen]  # (4, n, 4)
        predicted = boxes[0]
        if not np.isfinite(boxes).all():
            return None
        jac = np.moveaxis((boxes[1:] - predicted[None]) / np.asarray(JACOBIAN_STEPS_M)[:, None, None], 0, -1)  # (n, 4, 3)
        h = np.zeros((4 * seen.size, n))
        h[:, :3] = jac.reshape(-1, 3)
        for k in range(7, n):  # d box / d log size: the hull a step larger along that state (forward difference)
            larger = x[7:].copy()
            larger[k - 7] += SIZE_STEP
            grown = self._projector(larger, cache=False).project(x[None, :3], self.attitude(x, 1)).boxes[0, seen]
            if not np.isfinite(grown).all():
                return None
            h[:, k] = ((grown - predicted) / SIZE_STEP).reshape(-1)
        return predicted, h

    def _update(self, boxes_px: np.ndarray, seen: np.ndarray) -> str:
        """The measurement update of this frame's boxes: gated at the prediction, then iterated (Gauss-Newton on
        the same prior, relinearised at each new estimate) while a step still moves the position more than
        `iterate_above_m`: a track started or coasted far from the boxes is pulled onto them in one frame, with the
        covariance of where it lands, instead of a single linear step that stops short and claims to be sure."""
        assert self._x is not None and self._p is not None
        linear = self._linearise(self._x, seen)
        if linear is None:
            return "coast"
        predicted, h = linear
        z = np.asarray(boxes_px, np.float64)[seen].reshape(-1)
        sigma = np.empty_like(predicted)
        sigma[:, :2] = self.noise.centre_sigma_px
        sigma[:, 2:] = self.noise.size_sigma_px + self.noise.size_sigma_frac * np.abs(predicted[:, 2:])
        r = np.diag(np.square(sigma.reshape(-1)))
        y = z - predicted.reshape(-1)
        s = h @ self._p @ h.T + r
        try:
            s_inv = np.linalg.inv(s)
        except np.linalg.LinAlgError:
            return "coast"
        nis, gate = float(y @ s_inv @ y), self._gate(y.size)
        self._log_likelihood = -0.5 * (min(nis, gate) + float(np.linalg.slogdet(s)[1]) + y.size * math.log(2.0 * math.pi))
        if nis > gate:
            return "rejected"
        prior = self._x
        gain = self._p @ h.T @ s_inv
        estimate, previous = prior + gain @ y, prior
        for _ in range(self.config.max_iterations - 1):
            if float(np.linalg.norm(estimate[:3] - previous[:3])) <= self.config.iterate_above_m:
                break
            previous = estimate
            linear = self._linearise(previous, seen)
            if linear is None:
                break
            at, h_at = linear
            try:
                gain_at = self._p @ h_at.T @ np.linalg.inv(h_at @ self._p @ h_at.T + r)
            except np.linalg.LinAlgError:
                break
            estimate = prior + gain_at @ (z - at.reshape(-1) - h_at @ (prior - previous))
            gain, h = gain_at, h_at
        self._x = estimate
        identity_minus = np.eye(self._n) - gain @ h
        self._p = identity_minus @ self._p @ identity_minus.T + gain @ r @ gain.T  # Joseph form: stays symmetric PSD
        return "tracking"


class HullBank:
    """Box EKFs of one aircraft over the same frames, one per hull (the shapes of a fleet's types, each with its
    size state), whose output is the member that has explained the boxes best so far.

    Why: a size state scales a hull, it does not change its shape; a narrow-body hull scaled to a wide-body's span
    and height still puts its wing tips, engines and fin where a narrow-body has them, and the box's centre and
    aspect then read a few metres off in range near the runway (docs/TRAINING.md, "Hull bank"). A
    tower that does not know the type knows the shapes its fleet can show: each member carries one (`members`:
    projector of the hull, the type's approach pitch, the filter's configuration with its size state), the boxes
    decide between them. Each member's score is its log prior (`log_priors`, e.g. the log share of its shape's
    types in the training split) plus the sum of its box log-likelihoods (`BoxEkfEstimate.log_likelihood`) over
    the frames every member compared (so a member that restarts or coasts gains nothing from not being compared);
    the estimate is the best-scoring member's (ties: the first). A member whose score falls more than `prune_log`
    below the best is no longer stepped (its shape has lost; it saves the work). Each member restarts on its own
    rules (BoxEkf.step); the scores run over the whole approach, as the shape they compare does not change.
    """

    def __init__(self, members: list[tuple[BoxProjector, float, BoxEkfConfig]], course_deg: float, noise: BoxNoise,
                 log_priors: list[float] | None = None, prune_log: float | None = None) -> None:
        if not members:
            raise ValueError("a hull bank needs at least one member")
        self.filters = [BoxEkf(projector, course_deg, pitch_deg, noise, config) for projector, pitch_deg, config in members]
        self.scores = np.array(log_priors if log_priors is not None else np.zeros(len(members)), np.float64)
        if self.scores.shape != (len(members),):
            raise ValueError("one log prior per member")
        self.prune_log = prune_log
        self.active = np.ones(len(members), bool)
        self.best = int(np.argmax(self.scores))

    def step(self, t_s: float, boxes_px: np.ndarray, detected: np.ndarray, seed_m: np.ndarray | None,
             seed_sigma_m: np.ndarray, seed_up_m: float) -> BoxEkfEstimate:
        """BoxEkf.step of every active member; the best-scoring member's estimate (`self.best` its index)."""
        live = np.flatnonzero(self.active)
        estimates = {int(k): self.filters[k].step(t_s, boxes_px, detected, seed_m, seed_sigma_m, seed_up_m) for k in live}
        logs = [estimates[int(k)].log_likelihood for k in live]
        if len(live) > 1 and all(v is not None for v in logs):
            self.scores[live] += np.asarray(logs, np.float64)
        self.best = int(live[np.argmax(self.scores[live])])
        if self.prune_log is not None:
            self.active &= self.scores >= self.scores[self.best] - self.prune_log
        return estimates[self.best]
