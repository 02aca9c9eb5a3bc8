"""The approach volume: a box in the runway frame outside which the runtime refuses to report a position.

Why: an estimator fed a corrupt box, or a bundle whose scaling was edited, can put an aircraft on final approach
in the ocean; a tower display must never show that as a position. Estimates outside the volume are withheld (the
row keeps its frame with empty position fields, `cameras` empty), and the run
says so (the first time, then every `report_every` refusals). The default box is generous: 20 NM out, 1 NM past
the threshold (the runway and a go-around), 5 km either side of the centreline, up to 3 km above the threshold.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator

from towerkit.runtime.outputs import PositionRow


class ApproachVolume(BaseModel):
    """Bounds in the runway frame (along_m: + along the landing course, 0 at the threshold)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    along_min_m: float = -37_040.0
    along_max_m: float = 1_852.0
    cross_max_m: Annotated[float, Field(gt=0)] = 5_000.0
    up_min_m: float = -200.0
    up_max_m: float = 3_000.0

    @model_validator(mode="after")
    def _ordered(self) -> "ApproachVolume":
        if not (self.along_min_m < self.along_max_m and self.up_min_m < self.up_max_m):
            raise ValueError("approach volume: along_min_m < along_max_m and up_min_m < up_max_m are required")
        return self

    def problem(self, along_m: float, cross_m: float, up_m: float | None) -> str | None:
        """Why (along, cross, up) is outside the volume, or None when inside (NaN is outside)."""
        if not self.along_min_m <= along_m <= self.along_max_m:
            return f"along {along_m:.6g} m is outside {self.along_min_m:g} .. {self.along_max_m:g} m"
        if not abs(cross_m) <= self.cross_max_m:
            return f"cross {cross_m:.6g} m is outside +-{self.cross_max_m:g} m"
        if up_m is not None and not self.up_min_m <= up_m <= self.up_max_m:
            return f"height {up_m:.6g} m above the threshold is outside {self.up_min_m:g} .. {self.up_max_m:g} m"
        return None


class VolumeGate:
    """Withholds rows whose estimate lies outside the volume; counts them and tells `notify`."""

    def __init__(self, volume: ApproachVolume, threshold_h_ell_m: float, notify: Callable[[str], None],
                 report_every: int = 1000) -> None:
        self.volume = volume
        self.threshold_h_ell_m = float(threshold_h_ell_m)
        self.notify = notify
        self.report_every = report_every
        self.refused = 0

    def apply(self, row: PositionRow) -> PositionRow:
        if not row.located or row.along_m is None or row.cross_m is None:
            return row
        up = None if row.h_ell_m is None else row.h_ell_m - self.threshold_h_ell_m
        problem = self.volume.problem(row.along_m, row.cross_m, up)
        if problem is None:
            return row
        self.refused += 1
        if self.refused == 1 or self.refused % self.report_every == 0:
            self.notify(f"frame {row.frame}: estimate refused, outside the approach volume ({problem}); "
                        f"{self.refused} refused so far")
        withheld = dict.fromkeys(("lat_deg", "lon_deg", "h_ell_m", "h_msl_m", "along_m", "cross_m", "dtt_nm",
                                  "raw_lat_deg", "raw_lon_deg", "raw_h_ell_m"))
        return replace(row, cameras=(), **withheld)
