"""Per-frame Cramer-Rao bound on the aircraft position from the boxes of all detecting cameras.

Measurement model of one frame: every camera c that detected the aircraft reports b_c = (x, y, w, h) =
b_c(p) + noise, with independent Gaussian noise of the detector model (docs/CONVENTIONS.md section 6): centre sigma_xy,
size sigma = size_sigma_px + size_sigma_frac * (true size). The Fisher information of p = (along, cross, up) is

    F = sum_c J_c^T Sigma_c^-1 J_c,        J_c = d b_c / d p   (4 x 3, central differences through BoxProjector:
                                                                  the real projection of the aircraft shape)

and any unbiased per-frame estimator has covariance >= F^-1. Missed detections contribute nothing. The bound knows
the true attitude (it is a limit, not a method), and it ignores the detector's miss statistics and any trajectory
prior: a method that knows where aircraft fly or filters over time is biased per frame and can beat it.

The "on the profile" variant is the bound for an estimator that knows the aircraft flies the runway's nominal
vertical profile exactly, up = profile(along): two unknowns (along, cross) with
J' = [dJ/d along + profile'(along) dJ/d up, dJ/d cross]. With profile' = 0 (the level segment) this is the
height-known bound; on the glide path, where a camera near touchdown sees the elevation angle hardly change with
range, it is much weaker. The "on the path" variant also fixes cross = 0 (the localizer centreline): one unknown,
along, with J'' = dJ/d along + profile'(along) dJ/d up. For cameras beside the runway the lateral prior is the
strong one: a bearing that must meet the centreline fixes the range. Simulated aircraft stay within a few metres of
that path inside ~7 NM (outside it they are still capturing the localizer), so a model trained on such approaches
can exploit it; each variant is a lower bound for an estimator that knows at most that much.

Summaries per distance bin are root-mean-square over frames (sqrt of the mean variance), directly comparable with
a method's RMS error, and the mean Euclidean error an efficient estimator would make (E|e| of the bivariate
normal N(0, F^-1 horizontal), averaged over frames).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict

from towerkit.camera.box_projection import Attitude, BoxProjector
from towerkit.evaluate.stats import BIN_EDGES_NM, bin_labels, distance_bin_index
from towerkit.detect.noise import NoiseConfig


def measurement_sigmas(true_boxes_px: np.ndarray, noise: NoiseConfig) -> np.ndarray:
    """(S, N, 4) one-sigma of x, y, w, h under the noise model, from the TRUE box sizes."""
    b = np.asarray(true_boxes_px, np.float64)
    sigma = np.empty_like(b)
    sigma[..., 0:2] = noise.centre_sigma_px
    sigma[..., 2:4] = noise.size_sigma_px + noise.size_sigma_frac * np.abs(b[..., 2:4])
    return sigma


def fisher_information(jacobian: np.ndarray, sigmas: np.ndarray, detected: np.ndarray) -> np.ndarray:
    """(S, N, 4, 3) Jacobians, (S, N, 4) sigmas, (S, N) detected -> (S, 3, 3) Fisher information (1/m^2)."""
    weight = np.where(np.asarray(detected, bool)[..., None], 1.0 / np.square(sigmas), 0.0)
    jac = np.nan_to_num(np.asarray(jacobian, np.float64))
    return np.einsum("snki,snk,snkj->sij", jac, np.nan_to_num(weight), jac)


def _inverse(matrices: np.ndarray) -> np.ndarray:
    """Batched inverse; NaN for singular or ill-conditioned matrices (no information)."""
    out = np.full_like(matrices, np.nan)
    cond = np.linalg.cond(matrices)
    ok = np.isfinite(cond) & (cond < 1e15)
    if ok.any():
        out[ok] = np.linalg.inv(matrices[ok])
    return out


def expected_norm(var_a: np.ndarray, var_b: np.ndarray, cov_ab: np.ndarray, nodes: int = 64) -> np.ndarray:
    """E|e| for e ~ N(0, [[var_a, cov_ab], [cov_ab, var_b]]): sqrt(pi/2) times the angular mean of the standard
    deviation along each direction (midpoint rule on a periodic integrand: spectrally accurate for a proper
    ellipse, ~4e-4 relative for a degenerate one with 64 nodes)."""
    theta = (np.arange(nodes) + 0.5) * (2.0 * np.pi / nodes)
    c, s = np.cos(theta), np.sin(theta)
    var_dir = var_a[..., None] * c * c + var_b[..., None] * s * s + 2.0 * cov_ab[..., None] * c * s
    return np.sqrt(np.pi / 2.0) * np.sqrt(np.maximum(var_dir, 0.0)).mean(axis=-1)


@dataclass(frozen=True)
class FrameBound:
    """Per-frame bound (S,): covariance (S, 3, 3) m^2 (NaN without detections), the horizontal covariance of the
    on-the-profile bound (S, 3, 3; its up row and column are zero: up follows along) and the along-track variance
    of the on-the-path bound (S,)."""

    covariance_m2: np.ndarray
    covariance_profile_m2: np.ndarray
    along_var_path_m2: np.ndarray
    #: The Fisher information F (S, 3, 3) 1/m^2 itself (zero without detections): what a filter over time adds up
    #: (towerkit.evaluate.posterior_bound); None for bounds not built from per-frame information.
    information_m2inv: np.ndarray | None = None

    @property
    def along_sigma_m(self) -> np.ndarray:
        return np.sqrt(self.covariance_m2[:, 0, 0])

    @property
    def cross_sigma_m(self) -> np.ndarray:
        return np.sqrt(self.covariance_m2[:, 1, 1])

    @property
    def up_sigma_m(self) -> np.ndarray:
        return np.sqrt(self.covariance_m2[:, 2, 2])

    @property
    def horizontal_var_m2(self) -> np.ndarray:
        return self.covariance_m2[:, 0, 0] + self.covariance_m2[:, 1, 1]

    @property
    def horizontal_sigma_m(self) -> np.ndarray:
        """sqrt(trace of the horizontal block): the bound on the RMS horizontal (Euclidean) error."""
        return np.sqrt(self.horizontal_var_m2)

    def take(self, index: np.ndarray) -> "FrameBound":
        info = None if self.information_m2inv is None else self.information_m2inv[index]
        return FrameBound(self.covariance_m2[index], self.covariance_profile_m2[index], self.along_var_path_m2[index], info)

    def expected_euclidean_m(self, on_profile: bool = False) -> np.ndarray:
        """Mean horizontal error of an efficient estimator (E|e| of the horizontal block), per frame."""
        c = self.covariance_profile_m2 if on_profile else self.covariance_m2
        return expected_norm(c[:, 0, 0], c[:, 1, 1], c[:, 0, 1])


def cramer_rao_bound(
    projector: BoxProjector,
    runway_m: np.ndarray,
    attitude: Attitude,
    true_boxes_px: np.ndarray,
    detected: np.ndarray,
    noise: NoiseConfig,
    profile_slope: np.ndarray | None = None,
) -> FrameBound:
    """The bound of every frame at its true position and attitude with the cameras that detected it.

    `profile_slope` (S,) is d up / d along of the nominal vertical profile at each frame (None: 0, i.e. the on-profile
    variant becomes the height-known bound)."""
    jac = projector.jacobian(runway_m, attitude)
    sigmas = measurement_sigmas(true_boxes_px, noise)
    fisher = fisher_information(jac, sigmas, detected)
    slope = np.zeros(jac.shape[0]) if profile_slope is None else np.asarray(profile_slope, np.float64)
    along_on_profile = jac[..., 0] + slope[:, None, None] * jac[..., 2]
    constrained = fisher_information(np.stack([along_on_profile, jac[..., 1]], axis=-1), sigmas, detected)
    on_path = fisher_information(along_on_profile[..., None], sigmas, detected)[:, 0, 0]
    with np.errstate(divide="ignore"):
        path_var = np.where(on_path > 0.0, 1.0 / on_path, np.nan)
    return FrameBound(_inverse(fisher), _padded(_inverse(constrained)), path_var, fisher)


def _padded(cov2: np.ndarray) -> np.ndarray:
    out = np.zeros((cov2.shape[0], 3, 3))
    out[:, :2, :2] = cov2
    out[np.isnan(cov2).any(axis=(1, 2))] = np.nan
    return out


def _rms(values_m2: np.ndarray) -> float | None:
    v = values_m2[np.isfinite(values_m2)]
    return float(np.sqrt(v.mean())) if v.size else None


def _mean(values: np.ndarray) -> float | None:
    v = values[np.isfinite(values)]
    return float(v.mean()) if v.size else None


class BoundBin(BaseModel):
    """The bound summarised over one distance bin's frames (metres)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    label: str
    n: int
    along_rms_m: float | None
    cross_rms_m: float | None
    up_rms_m: float | None
    horizontal_rms_m: float | None
    horizontal_median_m: float | None
    expected_euclidean_m: float | None
    along_rms_profile_m: float | None
    horizontal_rms_profile_m: float | None
    expected_euclidean_profile_m: float | None
    #: On the path the error is along-track only: RMS = sigma, efficient mean error = sigma sqrt(2 / pi).
    horizontal_rms_path_m: float | None = None
    expected_euclidean_path_m: float | None = None


def summarise_bound(bound: FrameBound, dtt_nm: np.ndarray, edges_nm: Sequence[float] = BIN_EDGES_NM) -> tuple[BoundBin, ...]:
    """Per-bin RMS of the bound's standard deviations (sqrt of the mean variance over the bin's frames)."""
    bins = distance_bin_index(dtt_nm, edges_nm)
    cov, known = bound.covariance_m2, bound.covariance_profile_m2
    expected, expected_known = bound.expected_euclidean_m(), bound.expected_euclidean_m(on_profile=True)
    horizontal = bound.horizontal_sigma_m
    rows = []
    for i, label in enumerate(bin_labels(edges_nm)):
        inside = (bins == i) & np.isfinite(cov[:, 0, 0])
        h = horizontal[inside]
        rows.append(BoundBin(
            label=label,
            n=int(inside.sum()),
            along_rms_m=_rms(cov[inside, 0, 0]),
            cross_rms_m=_rms(cov[inside, 1, 1]),
            up_rms_m=_rms(cov[inside, 2, 2]),
            horizontal_rms_m=_rms(bound.horizontal_var_m2[inside]),
            horizontal_median_m=float(np.median(h)) if h.size else None,
            expected_euclidean_m=_mean(expected[inside]),
            along_rms_profile_m=_rms(known[inside, 0, 0]),
            horizontal_rms_profile_m=_rms(known[inside, 0, 0] + known[inside, 1, 1]),
            expected_euclidean_profile_m=_mean(expected_known[inside]),
            horizontal_rms_path_m=_rms(bound.along_var_path_m2[inside]),
            expected_euclidean_path_m=_mean(np.sqrt(2.0 / np.pi * bound.along_var_path_m2[inside])),
        ))
    return tuple(rows)
