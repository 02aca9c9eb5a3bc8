"""Linear Kalman filter pieces as pure numpy functions (no state, never mutating their inputs).

State layout for D measured axes and motion order k (2: position, velocity; 3: + acceleration):
x = [p_0..p_{D-1}, v_0..v_{D-1}(, a_0..a_{D-1})], shape (k * D,). The per-axis models are the textbook
discretised white-noise models (Bar-Shalom, Li, Kirubarajan, "Estimation with Applications to Tracking and
Navigation", 6.2-6.3), combined over axes by Kronecker products so that each axis has its own noise density.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def _axis_model(dt_s: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """One axis: transition (k, k) and process covariance (k, k) per unit spectral density."""
    t = dt_s
    if order == 2:  # white acceleration
        f = np.array([[1.0, t], [0.0, 1.0]])
        q = np.array([[t**3 / 3.0, t**2 / 2.0], [t**2 / 2.0, t]])
    elif order == 3:  # white jerk
        f = np.array([[1.0, t, t**2 / 2.0], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
        q = np.array([
            [t**5 / 20.0, t**4 / 8.0, t**3 / 6.0],
            [t**4 / 8.0, t**3 / 3.0, t**2 / 2.0],
            [t**3 / 6.0, t**2 / 2.0, t],
        ])
    else:
        raise ValueError(f"motion order must be 2 (constant velocity) or 3 (constant acceleration), got {order}")
    return f, q


def motion_model(dt_s: float, order: int, psd: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) for a step of `dt_s` seconds over D = len(psd) axes; `psd` per axis in (m^2 / s^(2 order - 1))."""
    if dt_s < 0.0:
        raise ValueError(f"time step must be >= 0 (got {dt_s} s): positions must come in time order")
    f, q = _axis_model(dt_s, order)
    d = len(psd)
    return np.kron(f, np.eye(d)), np.kron(q, np.diag(np.asarray(psd, np.float64)))


def measurement_matrix(dims: int, order: int) -> np.ndarray:
    """H (D, k * D): the filter measures positions only."""
    h = np.zeros((dims, dims * order))
    h[:, :dims] = np.eye(dims)
    return h


def predict(x: np.ndarray, p: np.ndarray, f: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Prior (x, P) one step ahead."""
    return f @ x, f @ p @ f.T + q


def innovation(x: np.ndarray, p: np.ndarray, h: np.ndarray, z: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Innovation y = z - H x, its covariance S = H P H^T + R, and the squared Mahalanobis distance y^T S^-1 y."""
    y = np.asarray(z, np.float64) - h @ x
    s = h @ p @ h.T + r
    return y, s, float(y @ np.linalg.solve(s, y))


def update(x: np.ndarray, p: np.ndarray, h: np.ndarray, y: np.ndarray, s: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Posterior (x, P) after accepting innovation y; Joseph form keeps P symmetric positive definite."""
    gain = np.linalg.solve(s, h @ p).T  # P H^T S^-1 (S and P symmetric)
    x_new = x + gain @ y
    i_kh = np.eye(p.shape[0]) - gain @ h
    p_new = i_kh @ p @ i_kh.T + gain @ r @ gain.T
    return x_new, (p_new + p_new.T) / 2.0


def chi2_quantile(probability: float, dof: int) -> float:
    """Chi-square quantile (closed-form CDFs, bisection): the innovation gate. 1 to 3 degrees of freedom, and any
    even number (the box EKF's 4 per camera): 1 - exp(-x/2) sum_{i < k/2} (x/2)^i / i!. No scipy: the tower
    install has none."""
    if not 0.0 < probability < 1.0:
        raise ValueError(f"gate probability must be in (0, 1), got {probability}")

    def cdf(x: float) -> float:
        if dof == 1:
            return math.erf(math.sqrt(x / 2.0))
        if dof == 3:
            return math.erf(math.sqrt(x / 2.0)) - math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)
        if dof >= 2 and dof % 2 == 0:
            half, term, total = x / 2.0, 1.0, 0.0
            for i in range(dof // 2):
                total += term
                term *= half / (i + 1)
            return 1.0 - math.exp(-half) * total
        raise ValueError(f"chi2_quantile supports 1 to 3 or an even number of degrees of freedom, got {dof}")

    low, high = 0.0, 1.0
    while cdf(high) < probability:
        high *= 2.0
    for _ in range(100):
        mid = (low + high) / 2.0
        low, high = (mid, high) if cdf(mid) < probability else (low, mid)
    return (low + high) / 2.0
