"""Summary statistics of error samples, grouped by the distance bins of towerkit.geo.bins.

Every table in a towerkit report is built from `Summary` (n, mean, std, median, p95) so that the numbers in
report.md, metrics.json and the figures are the same numbers. Standard deviations are sample standard deviations
(ddof = 1), as a table reader assumes; a group with fewer than two samples has no std.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict

from towerkit.geo.bins import BIN_EDGES_NM, bin_label, bin_labels, bin_title, distance_bin_index

__all__ = ["BIN_EDGES_NM", "Summary", "bin_label", "bin_labels", "bin_title", "distance_bin_index", "label_of_bin"]


def label_of_bin(bin_nm: float, edges_nm: Sequence[float] = BIN_EDGES_NM) -> str | None:
    """The label of the distance bin whose upper edge is `bin_nm` (10.0 -> '(8,10]'), or None."""
    return next((label for edge, label in zip(edges_nm[1:], bin_labels(edges_nm)) if abs(edge - bin_nm) < 1e-9), None)


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


class Summary(BaseModel):
    """n, mean, std (ddof=1), median and 95th percentile of one group of samples (None where undefined)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    n: int
    mean: float | None = None
    std: float | None = None
    median: float | None = None
    p95: float | None = None

    @classmethod
    def of(cls, values: np.ndarray) -> "Summary":
        """Summary of the finite entries of `values` (NaN entries are not counted)."""
        v = np.asarray(values, dtype=np.float64).ravel()
        v = v[np.isfinite(v)]
        if v.size == 0:
            return cls(n=0)
        return cls(
            n=int(v.size),
            mean=_finite_or_none(v.mean()),
            std=_finite_or_none(v.std(ddof=1)) if v.size > 1 else None,
            median=_finite_or_none(np.median(v)),
            p95=_finite_or_none(np.percentile(v, 95.0)),
        )

    @property
    def rms(self) -> float | None:
        """Root mean square implied by mean and std (sqrt(mean^2 + std^2 (n-1)/n)); None when undefined."""
        if self.mean is None:
            return None
        std = self.std or 0.0
        return float(np.sqrt(self.mean**2 + std**2 * (self.n - 1) / self.n))

    def mean_pm_std(self, digits: int = 1) -> str:
        """'16.5 ± 28.0' (or '-' for an empty group) for tables."""
        if self.mean is None:
            return "-"
        if self.std is None:
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} ± {self.std:.{digits}f}"
