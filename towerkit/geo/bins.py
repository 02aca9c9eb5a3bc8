"""The benchmark's distance bins (docs/CONVENTIONS.md section 3): rows "2, 4, 6, 8, 10 NM" are the bins (0,2], (2,4],
(4,6], (6,8], (8,10] of TRUE distance to touchdown, open on the left and closed on the right.

One definition for every table that bins by distance: detection scores (`towerkit detect-eval`), training summaries
and the evaluation report; here, on the tower side, so detection needs nothing of evaluation.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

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
