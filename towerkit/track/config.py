"""The track filter's configuration: motion model, process noise, gate, coasting, and the measurement-noise table.

The measurement noise is not a hand-tuned constant: a learned estimator's error grows steeply with range (metres at
2 NM, a hundred at 10 NM), so the filter takes a per-distance-bin sigma table, by default derived from the model's
own validation metrics (config.json `metrics.val.bins`, copied into a bundle's manifest). A new model therefore
brings its own noise model and nobody retunes the filter per model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

PositiveFloat = Annotated[float, Field(gt=0.0)]

#: Gaussian consistency factor: for e ~ N(0, s^2), E|e| = s * sqrt(2 / pi), so s = E|e| * sqrt(pi / 2).
MEAN_ABS_TO_SIGMA = math.sqrt(math.pi / 2.0)


class MeasurementNoise(BaseModel):
    """One-sigma per-frame error of the position estimator per distance bin (upper edges `bins_nm`, NM to touchdown).

    Sigmas are interpolated linearly between bin centres and held constant beyond the first and last centre, so the
    noise grows smoothly along the approach instead of jumping at bin edges.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    bins_nm: tuple[PositiveFloat, ...]
    along_sigma_m: tuple[PositiveFloat, ...]
    cross_sigma_m: tuple[PositiveFloat, ...]
    #: Height sigma per bin (only used when the estimator regresses height).
    up_sigma_m: tuple[PositiveFloat, ...] | None = None
    #: The same table for an estimate that one camera alone gave (`sigma_m(..., views=1)`; None: one table for
    #: every estimate). Why: at 10 NM a two-camera rig's one-view estimate is about 3x its all-frames RMS (range
    #: from the box width alone), so a track started or restarted on such a frame with the all-frames sigma trusts
    #: a seed kilometres off and gates out the triangulated frames after it (docs/TRAINING.md, "One-view seeds").
    one_view_along_sigma_m: tuple[PositiveFloat, ...] | None = None
    one_view_cross_sigma_m: tuple[PositiveFloat, ...] | None = None
    one_view_up_sigma_m: tuple[PositiveFloat, ...] | None = None
    #: Where the numbers come from (e.g. "config.json metrics.val, rms"), for reports.
    source: str = ""

    @model_validator(mode="after")
    def _parallel(self) -> "MeasurementNoise":
        n = len(self.bins_nm)
        optional = (self.up_sigma_m, self.one_view_along_sigma_m, self.one_view_cross_sigma_m, self.one_view_up_sigma_m)
        lengths = {len(self.along_sigma_m), len(self.cross_sigma_m)} | {len(c) for c in optional if c}
        if (self.one_view_along_sigma_m is None) != (self.one_view_cross_sigma_m is None):
            raise ValueError("one_view_along_sigma_m and one_view_cross_sigma_m come together (or neither)")
        if n == 0 or lengths != {n}:
            raise ValueError(f"bins_nm and the sigma tuples must be parallel and non-empty (got {n} bins, lengths {lengths})")
        if list(self.bins_nm) != sorted(set(self.bins_nm)):
            raise ValueError(f"bins_nm must be strictly increasing (got {self.bins_nm})")
        return self

    def scaled(self, factor: float, source: str | None = None) -> "MeasurementNoise":
        """Every sigma times `factor` (e.g. the full per-frame RMS back from the filter's white part)."""
        def times(column: tuple[float, ...] | None) -> tuple[float, ...] | None:
            return None if column is None else tuple(v * factor for v in column)

        return self.model_copy(update={
            "along_sigma_m": times(self.along_sigma_m), "cross_sigma_m": times(self.cross_sigma_m),
            "up_sigma_m": times(self.up_sigma_m), "one_view_along_sigma_m": times(self.one_view_along_sigma_m),
            "one_view_cross_sigma_m": times(self.one_view_cross_sigma_m),
            "one_view_up_sigma_m": times(self.one_view_up_sigma_m),
            "source": source if source is not None else f"{self.source} x{factor:g}"})

    def centres_nm(self) -> np.ndarray:
        edges = np.concatenate([[0.0], np.asarray(self.bins_nm, np.float64)])
        return (edges[:-1] + edges[1:]) / 2.0

    @property
    def has_one_view(self) -> bool:
        return self.one_view_along_sigma_m is not None

    def sigma_m(self, dtt_nm: float, dims: int, views: int | None = None) -> np.ndarray:
        """(dims,) sigma of (along, cross[, up]) at `dtt_nm` NM to touchdown, for an estimate from `views` cameras
        (1: the one-view columns when the table has them; None or more: the all-frames columns)."""
        centres = self.centres_nm()
        one = views == 1 and self.has_one_view
        columns = ([self.one_view_along_sigma_m, self.one_view_cross_sigma_m] if one
                   else [self.along_sigma_m, self.cross_sigma_m])
        if dims > 2:
            up = self.one_view_up_sigma_m if one else self.up_sigma_m
            if up is None:
                raise ValueError("this measurement-noise table has no up_sigma_m; the estimator predicts height")
            columns.append(up)
        return np.array([np.interp(dtt_nm, centres, np.asarray(c, np.float64)) for c in columns[:dims]])


class TrackerConfig(BaseModel):
    """How one aircraft's per-frame positions (runway frame: along, cross[, up]) are filtered.

    Defaults describe a transport aircraft on final approach: it flies down the landing course (+along) at
    ~150 kt, decelerates gently, and turns at most a few metres per second squared while intercepting the centreline.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: constant velocity (white acceleration) or constant acceleration (white jerk).
    motion: Literal["constant_velocity", "constant_acceleration"] = "constant_velocity"
    #: Spectral density of the white noise driving the highest state derivative, per axis (along, cross, up):
    #: acceleration in m^2/s^3 for constant velocity, jerk in m^2/s^5 for constant acceleration. Larger follows
    #: faster, smaller smooths more. Still far above what an aircraft does (the master-seed test approaches measure
    #: about 0.03 / 0.01 / 0.04, towerkit.evaluate.posterior_bound): part of the estimator's error is a bias that
    #: drifts over seconds, and a filter that smooths through that drift lags it. Chosen on the development seed
    #: (val + test scenarios of its short-schedule run, geometry-anchored estimator, 2026-12-19) together with
    #: WHITE_FRACTION: (250, 2) with R x0.5 (the choice for the earlier estimator, whose error drifted much more)
    #: gave 2.8 / 5.3 / 11.8 / 18.9 / 47.3 m at 2..10 NM, (2, 0.2) with R x0.35 2.0 / 3.3 / 6.5 / 10.8 / 38.9 m;
    #: 0.1 along made 6 NM worse (17 m: the gate rejects a drift it cannot follow).
    process_psd: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (2.0, 0.2, 1.0)
    #: Per-frame measurement sigma table; None: take it from the model's metrics (`measurement_noise_from_metrics`).
    measurement: MeasurementNoise | None = None
    #: Chi-square gate on the innovation (probability mass kept): measurements outside are rejected as outliers.
    gate_probability: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.999
    #: Without an accepted measurement for longer than this the track is dropped; the next measurement starts anew.
    max_coast_s: PositiveFloat = 2.0
    #: Velocity prior of a new track (along, cross, up) and its one-sigma: aircraft on final fly down the course.
    initial_velocity_mps: tuple[float, float, float] = (75.0, 0.0, -3.5)
    initial_velocity_sigma_mps: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (25.0, 10.0, 5.0)
    #: One-sigma of the initial acceleration (constant-acceleration model only).
    initial_accel_sigma_mps2: PositiveFloat = 1.0
    #: Initiation, M of N: a new track is provisional until `confirm_hits` of its first `confirm_window`
    #: estimates agree with it; when it can no longer get there it is started again from the estimates it
    #: rejected (one wild first box cannot hold the track).
    confirm_hits: Annotated[int, Field(ge=1, le=100)] = 3
    confirm_window: Annotated[int, Field(ge=1, le=100)] = 5
    #: Restart: this many rejected estimates in a row that agree with each other (a track filter replayed over
    #: them accepts every one) replace the track; the filter was following something that is not the aircraft.
    restart_after_rejected: Annotated[int, Field(ge=2, le=10_000)] = 10

    @model_validator(mode="after")
    def _initiation(self) -> "TrackerConfig":
        if self.confirm_hits > self.confirm_window:
            raise ValueError(f"confirm_hits ({self.confirm_hits}) must be <= confirm_window ({self.confirm_window})")
        return self

    def with_measurement(self, noise: MeasurementNoise) -> "TrackerConfig":
        return self.model_copy(update={"measurement": noise})


SigmaStatistic = Literal["rms", "mean_abs"]


def _bin_sigma(row: Mapping[str, Any], name: str, statistic: SigmaStatistic) -> float:
    """Sigma of one error component from a bin's mean and std of |e| (towerkit.train.scoring.summarise).

    'rms': sqrt(mean^2 + std^2) = sqrt(E e^2), exact but inflated by the heavy tail the gate removes anyway;
    'mean_abs': E|e| * sqrt(pi/2), the Gaussian sigma with the same mean absolute error (robust to the tail)."""
    # A bin without samples is written to JSON as null (NaN): it counts as missing and takes the nearest bin's value.
    mean, std = (math.nan if row.get(key) is None else float(row[key]) for key in (f"{name}_mean", f"{name}_std"))
    if statistic == "rms":
        return math.sqrt(mean**2 + std**2)
    return mean * MEAN_ABS_TO_SIGMA


#: R is the frame-to-frame (white) part of the estimator's error, about a third of its per-frame RMS (see
#: `TrackerConfig.process_psd`, chosen with it on the development seed); the drifting rest is followed by the
#: process noise, not averaged.
WHITE_FRACTION = 0.35


def measurement_noise_from_metrics(
    metrics: Mapping[str, Any], statistic: SigmaStatistic = "rms", scale: float = WHITE_FRACTION,
    with_height: bool = False,
) -> MeasurementNoise | None:
    """The sigma table from a run's `metrics` (config.json, or a bundle manifest's `metrics`): the validation split
    (`val`) only; None when it has no per-bin rows (callers then use DEFAULT_MEASUREMENT and say so). Never the
    test split: the filter is scored on it, so a table fitted to its errors would tune the filter on the test
    (issue 11). Each sigma is `scale` x the statistic.

    Bins without samples take the nearest bin's values. The up sigma (models with height) follows from the
    Euclidean error: E e_euclid^2 = E e_along^2 + E e_cross^2 + E e_up^2. When the metrics also hold
    `val_one_view` (the validation split seen by each camera alone, towerkit.train.validation.one_view_summary),
    its columns become the one-view table, each bin at least the all-frames one.
    """
    columns = _sigma_columns(metrics.get("val"), statistic, scale, with_height)
    if columns is None:
        return None
    edges, table = columns
    one_view = _sigma_columns(metrics.get("val_one_view"), statistic, scale, with_height)
    extra: dict[str, Any] = {}
    if one_view is not None and one_view[0] == edges:
        for name, field in (("along_m", "one_view_along_sigma_m"), ("cross_m", "one_view_cross_sigma_m"),
                            ("up_m", "one_view_up_sigma_m")):
            if name in table:
                extra[field] = tuple(max(a, b) for a, b in zip(one_view[1][name], table[name]))
    return MeasurementNoise(
        bins_nm=tuple(edges), along_sigma_m=tuple(table["along_m"]), cross_sigma_m=tuple(table["cross_m"]),
        up_sigma_m=None if "up_m" not in table else tuple(table["up_m"]), **extra,
        source=(f"metrics.val ({statistic}{'' if scale == 1.0 else f' x{scale:g}'})"
                + ("; one view: metrics.val_one_view" if extra else "")),
    )


def _sigma_columns(summary: Any, statistic: SigmaStatistic, scale: float, with_height: bool
                   ) -> tuple[list[float], dict[str, list[float]]] | None:
    """Bin edges and the along, cross (and up) sigma columns of one split's summary; None without per-bin rows."""
    bins = summary.get("bins") if isinstance(summary, Mapping) else None
    if not bins:
        return None
    rows = sorted((r for r in bins if "bin_nm" in r), key=lambda r: float(r["bin_nm"]))
    edges = [float(r["bin_nm"]) for r in rows]
    table = {name: [_bin_sigma(r, name, statistic) * scale for r in rows] for name in ("along_m", "cross_m", "euclidean_m")}
    if with_height:
        table["up_m"] = [math.sqrt(max(e * e - a * a - c * c, 0.0)) if all(map(math.isfinite, (a, c, e))) else math.nan
                         for a, c, e in zip(table["along_m"], table["cross_m"], table["euclidean_m"])]
    names = ("along_m", "cross_m", "up_m") if with_height else ("along_m", "cross_m")
    filled = {name: _fill_nearest(edges, table[name]) for name in names}
    if any(v is None for v in filled.values()):
        return None
    out: dict[str, list[float]] = {name: list(v) for name, v in filled.items() if v is not None}
    if "up_m" in out:  # a bin whose Euclidean error is all horizontal still has some height noise
        out["up_m"] = [max(u, 0.1 * a) for u, a in zip(out["up_m"], out["along_m"])]
    return edges, out


def _fill_nearest(edges: list[float], values: list[float]) -> list[float] | None:
    """Replace non-finite or non-positive entries by the nearest good bin's value (None: no good bin)."""
    good = [i for i, v in enumerate(values) if math.isfinite(v) and v > 0.0]
    if not good:
        return None
    return [values[i] if i in good else values[min(good, key=lambda g: abs(edges[g] - edges[i]))] for i in range(len(values))]


#: For bundles that carry no per-bin metrics: WHITE_FRACTION x the validation RMS of a two-camera learned estimator
#: at WSSS (rounded up). Better than no filter, but a model's own table is always preferred.
DEFAULT_MEASUREMENT = MeasurementNoise(
    bins_nm=(2.0, 4.0, 6.0, 8.0, 10.0),
    along_sigma_m=(5.0, 10.0, 16.0, 60.0, 70.0),
    cross_sigma_m=(1.0, 1.0, 1.0, 2.5, 4.0),
    up_sigma_m=(1.5, 2.5, 4.0, 8.0, 10.0),
    source="towerkit.track.DEFAULT_MEASUREMENT",
)
