"""The published figures we compare against: Table II and the MAPE of Ali, Pham and Alam (seed paper).

Kept as data (not prose) so a report can print them beside ours and test whether a geometry's Cramer-Rao bound
makes them reachable. Units: latitude/longitude errors in 1e-5 degrees (signed), along/cross/Euclidean in metres;
every entry is (mean, std) over the frames of one distance bin.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table II: the bin "bin_nm" is (bin_nm - 2, bin_nm] NM to touchdown."""

    bin_nm: float
    lat_1e5deg: tuple[float, float]
    lon_1e5deg: tuple[float, float]
    along_m: tuple[float, float]
    cross_m: tuple[float, float]
    euclidean_m: tuple[float, float]

    @property
    def euclidean_rms_m(self) -> float:
        """RMS horizontal error implied by mean and std (for comparison with a bound on the mean square)."""
        mean, std = self.euclidean_m
        return float((mean**2 + std**2) ** 0.5)


#: Table II of the paper ("metric values are reported as mean +- standard deviation").
PAPER_TABLE_II: tuple[PaperRow, ...] = (
    PaperRow(2.0, (-6.1, 25.7), (-1.5, 13.3), (16.5, 28.0), (2.0, 3.4), (16.7, 28.2)),
    PaperRow(4.0, (2.1, 6.4), (1.2, 2.8), (6.6, 4.7), (0.8, 0.5), (6.6, 4.8)),
    PaperRow(6.0, (1.1, 18.5), (0.6, 8.2), (14.6, 16.8), (1.8, 2.0), (14.7, 16.9)),
    PaperRow(8.0, (-33.6, 60.1), (-15.2, 27.9), (62.8, 54.8), (7.6, 6.6), (63.4, 55.2)),
    PaperRow(10.0, (-35.8, 27.0), (-16.2, 11.8), (46.8, 26.8), (5.6, 3.2), (47.3, 27.0)),
)

#: The paper's MAPE of latitude and longitude after training ("stabilize at around 0.2 %").
PAPER_MAPE_PCT: float = 0.2


def paper_row(bin_nm: float) -> PaperRow | None:
    """The paper's row for the bin whose upper edge is `bin_nm` (None when the paper has none)."""
    for row in PAPER_TABLE_II:
        if abs(row.bin_nm - bin_nm) < 1e-9:
            return row
    return None
