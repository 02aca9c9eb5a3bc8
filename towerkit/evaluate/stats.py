"""Summary statistics of error samples and the distance bins of DESIGN.md section 3.

Every table in a towerkit report is built from `Summary` (n, mean, std, median, p95) so that the numbers in
report.md, metrics.json and the figures are the same numbers. Standard deviations are sample standard deviations
(ddof = 1), as a table reader assumes; a group with fewer than two samples has no std.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict

#: Table rows "2, 4, 6, 8, 10 NM" are the bins (0,2], (2,4], (4,6], (6,8], (8,10] of TRUE distance to touchdown.
BIN_EDGES_NM: tuple[float, ...] = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0)


def bin_label(low_nm: float, high_nm: float) -> str:
    """'(2,4]' style label of one distance bin."""
    return f"({low_nm:g},{high_nm:g}]"


def bin_title(bin_nm: float | str) -> str:
    """The one name every table, report and command prints for a distance bin (docs/CONVENTIONS.md section 3):
    '2 NM' for (0,2]. Takes the bin's upper edge in NM or its internal '(0,2]' label."""
    high = float(bin_nm.rstrip("]").split(",")[-1]) if isinstance(bin_nm, str) else float(bin_nm)
    return f"{high:g} NM"


def bin_labels(edges_nm: Sequence[float] = BIN_EDGES_NM) -> tuple[str, ...]:
    return tuple(bin_label(lo, hi) for lo, hi in zip(edges_nm[:-1], edges_nm[1:]))


def distance_bin_index(dtt_nm: np.ndarray, edges_nm: Sequence[float] = BIN_EDGES_NM) -> np.ndarray:
    """(S,) true distance to touchdown (NM) -> (S,) bin index 0..len(edges)-2, or -1 outside every bin.

    Bins are open on the left and closed on the right, so exactly 2.0 NM belongs to the "2 NM" row.
    """
    dtt = np.asarray(dtt_nm, dtype=np.float64)
    edges = np.asarray(edges_nm, dtype=np.float64)
    index = np.searchsorted(edges, dtt, side="left") - 1
    inside = (dtt > edges[0]) & (dtt <= edges[-1])
    return np.where(inside, index, -1)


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
