"""The posterior Cramer-Rao bound over time: the limit for an estimator that reads the whole past of an approach.

The per-frame bound (towerkit.evaluate.bound) limits an estimator that sees one frame-set; a filter that adds up
frames under a motion model can go below it. The bound that limits such an estimator is the posterior (Bayesian)
Cramer-Rao bound of Tichavsky, Muravchik and Nehorai (IEEE Trans. Signal Processing 46(5), 1998) for the state
x = (position, velocity) in the runway frame, with the constant-velocity motion model of the track filter
(white acceleration of spectral density q per axis; towerkit.track.kalman.motion_model) and the per-frame Fisher
information F_k of the boxes (the per-frame bound's J^T Sigma^-1 J at the true position and attitude):

    J_0 = blockdiag(F_0, diag(1 / sigma_v^2)),       J_k = (Q_k + A_k J_{k-1}^-1 A_k^T)^-1 + H^T F_k H,

and the covariance of any estimator of frame k's position from frames 0..k is >= the position block of J_k^-1.
Evaluated along the true trajectory (the conditional form: the trajectory is given, the detector noise is random).

Which q: the bound is only as tight as the motion model is true. Two are reported:
- "trajectories": q measured from the test approaches themselves (changes of the mean velocity between adjacent
  1 s windows: (2/3) q T for white acceleration). An estimator that knew how smoothly these aircraft fly could reach it.
- "track filter": q of the track filter's own motion model (TrackerConfig.process_psd), far larger along-track
  because the filter follows the per-frame estimator's drifting bias; the bound for an estimator that assumes
  that much manoeuvring.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from towerkit.evaluate.bound import BoundBin, FrameBound, summarise_bound
from towerkit.track.kalman import motion_model

#: Window (s) over which velocity changes are measured for the "trajectories" spectral density.
PSD_WINDOW_S = 1.0
#: Floor on a measured spectral density (m^2/s^3): a perfectly straight simulated path must not make the bound 0.
MIN_PSD = 1e-4


def motion_psd_from_trajectories(
    t_s: np.ndarray, runway_m: np.ndarray, scenario_id: np.ndarray, window_s: float = PSD_WINDOW_S
) -> tuple[float, float, float]:
    """Per axis (along, cross, up) white-acceleration spectral density (m^2/s^3) that explains the velocity changes
    of the given true trajectories: velocities are position differences over T = `window_s` (the mean velocity of
    each window), and for white acceleration the change between two adjacent window means has variance (2/3) q T,
    so q = E[dv^2] / (2 T / 3). Mean included (a deceleration the estimator does not know about is manoeuvre it has
    to follow)."""
    squares, count = np.zeros(3), 0
    for scenario in dict.fromkeys(np.asarray(scenario_id).tolist()):
        rows = np.flatnonzero(scenario_id == scenario)
        rows = rows[np.argsort(t_s[rows], kind="stable")]
        t, p = np.asarray(t_s[rows], np.float64), np.asarray(runway_m[rows], np.float64)
        if len(t) < 3:
            continue
        grid = np.arange(t[0], t[-1], window_s)
        if len(grid) < 3:
            continue
        positions = np.stack([np.interp(grid, t, p[:, k]) for k in range(3)], axis=1)
        velocity = np.diff(positions, axis=0) / window_s
        change = np.diff(velocity, axis=0)
        squares += np.square(change).sum(axis=0)
        count += len(change)
    if count == 0:
        raise ValueError("no trajectory is long enough to measure its motion (need > 3 windows per approach)")
    psd = np.maximum(squares / count / (2.0 * window_s / 3.0), MIN_PSD)
    return (float(psd[0]), float(psd[1]), float(psd[2]))


def posterior_covariance(
    t_s: np.ndarray,
    scenario_id: np.ndarray,
    information_m2inv: np.ndarray,
    process_psd: Sequence[float],
    initial_velocity_sigma_mps: Sequence[float],
) -> np.ndarray:
    """(S, 3, 3) position block of the posterior bound at each frame (each approach from its first frame, in time
    order; the rows come back in the input order). `information_m2inv` (S, 3, 3) is each frame's box information
    (zero: no detection that frame, the bound only propagates)."""
    info = np.nan_to_num(np.asarray(information_m2inv, np.float64))
    out = np.full(info.shape, np.nan)
    h = np.hstack([np.eye(3), np.zeros((3, 3))])
    velocity_info = np.diag(1.0 / np.square(np.asarray(initial_velocity_sigma_mps, np.float64)))
    for scenario in dict.fromkeys(np.asarray(scenario_id).tolist()):
        rows = np.flatnonzero(scenario_id == scenario)
        rows = rows[np.argsort(t_s[rows], kind="stable")]
        j = np.zeros((6, 6))
        j[3:, 3:] = velocity_info
        previous_t = None
        for row in rows:
            if previous_t is not None:
                a, q = motion_model(float(t_s[row]) - previous_t, 2, process_psd)
                j = _inverse_spd(q + a @ _inverse_spd(j) @ a.T)
            j = j + h.T @ info[row] @ h
            previous_t = float(t_s[row])
            out[row] = _inverse_spd(j)[:3, :3]
    return out


def _inverse_spd(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive (semi-)definite matrix; a direction without information gets a huge
    variance instead of an exception (the first frames of a one-camera approach can leave one)."""
    try:
        inverse = np.linalg.inv(matrix)
    except np.linalg.LinAlgError:
        inverse = np.linalg.pinv(matrix + np.eye(len(matrix)) * 1e-12)
    return (inverse + inverse.T) / 2.0


def posterior_bound_bins(
    frame_bound: FrameBound,
    t_s: np.ndarray,
    scenario_id: np.ndarray,
    dtt_nm: np.ndarray,
    process_psd: Sequence[float],
    initial_velocity_sigma_mps: Sequence[float],
) -> tuple[BoundBin, ...]:
    """The posterior bound summarised per distance bin like the per-frame bound (RMS, mean error of an efficient
    estimator); the profile and path columns stay empty (no prior on where the aircraft flies)."""
    if frame_bound.information_m2inv is None:
        raise ValueError("the per-frame bound carries no Fisher information (built by cramer_rao_bound?)")
    covariance = posterior_covariance(t_s, scenario_id, frame_bound.information_m2inv, process_psd,
                                      initial_velocity_sigma_mps)
    nan = np.full_like(covariance, np.nan)
    over_time = FrameBound(covariance, nan, np.full(len(covariance), np.nan))
    return summarise_bound(over_time, dtt_nm)
