"""Bootstrap 95 % intervals of per-bin mean errors over test approaches (issue 11).

The frames of one approach are not independent (at 30 fps neighbours are near-duplicates, and a learned model's
error is a bias that drifts over tens of seconds), so a frame bootstrap would give intervals far too narrow. The unit
is the approach: each resample draws the test approaches with replacement and takes every frame of each drawn
approach; a bin's mean is then sum(errors) / count over the drawn approaches. With the benchmark's 5 test approaches
the intervals are wide and coarse (there are only 126 distinct resamples), which is the honest statement of what 5
approaches can show.

Differences between two methods use the same resamples for both (paired), so a method that is better on every
approach gets an interval that excludes 0 even when the two means' own intervals overlap.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict

from towerkit.evaluate.accuracy import MethodResult
from towerkit.evaluate.samples import EvalSet
from towerkit.evaluate.stats import BIN_EDGES_NM, bin_labels, distance_bin_index, label_of_bin

#: Resamples and interval level of every report (fixed, so the same command gives the same intervals).
N_RESAMPLES = 2000
LEVEL = 0.95
RESAMPLE_SEED = 0


class MeanInterval(BaseModel):
    """Mean over frames of one group and its approach-bootstrap percentile interval (None where undefined)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    label: str
    n_frames: int
    n_approaches: int
    mean: float | None
    low: float | None
    high: float | None

    def text(self, digits: int = 1) -> str:
        """'28.2 [21.0, 35.9]' for tables."""
        if self.mean is None:
            return "-"
        if self.low is None or self.high is None:
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


class MethodIntervals(BaseModel):
    """Intervals of one method's mean Euclidean error per distance bin and over all frames; with `versus`, also the
    paired difference (this method minus `versus`) per bin and overall."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    method: str
    #: "" for the nominal test frames, else the robustness condition it was scored under.
    condition: str = ""
    metric: str = "euclidean_m"
    by_distance: tuple[MeanInterval, ...]
    overall: MeanInterval
    versus: str | None = None
    difference_by_distance: tuple[MeanInterval, ...] = ()
    difference_overall: MeanInterval | None = None

    def bin(self, bin_nm: float) -> MeanInterval | None:
        label = label_of_bin(bin_nm)
        return next((g for g in self.by_distance if g.label == label), None)


def approach_weights(n_approaches: int, n_resamples: int = N_RESAMPLES, seed: int = RESAMPLE_SEED) -> np.ndarray:
    """(R, K) how often each of K approaches is drawn in each resample (rows sum to K)."""
    rng = np.random.default_rng(seed)
    return rng.multinomial(n_approaches, np.full(n_approaches, 1.0 / n_approaches), size=n_resamples).astype(np.float64)


def _sums(values: np.ndarray, approach: np.ndarray, approaches: Sequence[str], groups: np.ndarray, n_groups: int
          ) -> tuple[np.ndarray, np.ndarray]:
    """(K, G) sums and counts of the finite values per approach and group (group -1 = in no group)."""
    ok = np.isfinite(values) & (groups >= 0)
    index = {a: k for k, a in enumerate(approaches)}
    k = np.array([index[a] for a in approach[ok]], dtype=np.int64)
    flat = k * n_groups + groups[ok]
    size = len(approaches) * n_groups
    sums = np.bincount(flat, weights=values[ok], minlength=size).reshape(len(approaches), n_groups)
    counts = np.bincount(flat, minlength=size).reshape(len(approaches), n_groups).astype(np.float64)
    return sums, counts


def _resampled_means(weights: np.ndarray, sums: np.ndarray, counts: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return (weights @ sums) / (weights @ counts)


def _interval(label: str, point: float, draws: np.ndarray, n_frames: int, n_approaches: int, level: float) -> MeanInterval:
    finite = draws[np.isfinite(draws)]
    if n_frames == 0 or not np.isfinite(point):
        return MeanInterval(label=label, n_frames=n_frames, n_approaches=n_approaches, mean=None, low=None, high=None)
    if finite.size == 0 or n_approaches < 2:
        return MeanInterval(label=label, n_frames=n_frames, n_approaches=n_approaches, mean=float(point), low=None, high=None)
    tail = (1.0 - level) / 2.0 * 100.0
    low, high = np.percentile(finite, [tail, 100.0 - tail])
    return MeanInterval(label=label, n_frames=n_frames, n_approaches=n_approaches, mean=float(point),
                        low=float(low), high=float(high))


def method_intervals(
    method: str,
    values: np.ndarray,
    approach_id: np.ndarray,
    dtt_nm: np.ndarray,
    condition: str = "",
    reference: tuple[str, np.ndarray] | None = None,
    edges_nm: Sequence[float] = BIN_EDGES_NM,
    n_resamples: int = N_RESAMPLES,
    level: float = LEVEL,
    seed: int = RESAMPLE_SEED,
) -> MethodIntervals:
    """Per-bin and overall mean of `values` (S,) (NaN = not predicted) with approach-bootstrap intervals; with
    `reference` = (name, values of the same frames), also the paired difference `values - reference`'s means
    (each method's mean over the frames it predicted, as the tables show them)."""
    approach = np.asarray(approach_id).astype(str)
    approaches = sorted(set(approach.tolist()))
    weights = approach_weights(len(approaches), n_resamples, seed)
    groups, labels = distance_bin_index(np.asarray(dtt_nm, np.float64), edges_nm), bin_labels(edges_nm)
    n_bins = len(labels)
    everything = np.zeros(len(approach), dtype=np.int64)

    def summarise(v: np.ndarray) -> tuple[list[tuple[float, np.ndarray, int, int]], tuple[float, np.ndarray, int, int]]:
        sums, counts = _sums(v, approach, approaches, groups, n_bins)
        all_sums, all_counts = _sums(v, approach, approaches, everything, 1)
        out = []
        for b in range(n_bins + 1):
            s, c = (sums[:, b], counts[:, b]) if b < n_bins else (all_sums[:, 0], all_counts[:, 0])
            with np.errstate(invalid="ignore", divide="ignore"):
                point = float(s.sum() / c.sum()) if c.sum() > 0 else float("nan")
            draws = _resampled_means(weights, s[:, None], c[:, None])[:, 0]
            out.append((point, draws, int(c.sum()), int((c > 0).sum())))
        return out[:-1], out[-1]

    v = np.asarray(values, np.float64)
    per_bin, overall = summarise(v)
    rows = [_interval(label, *row, level) for label, row in zip(labels, per_bin)]
    total = _interval("all", *overall, level)
    if reference is None:
        return MethodIntervals(method=method, condition=condition, by_distance=tuple(rows), overall=total)
    ref_bins, ref_all = summarise(np.asarray(reference[1], np.float64))
    diff_rows = [
        _interval(label, a[0] - b[0], a[1] - b[1], min(a[2], b[2]), min(a[3], b[3]), level)
        for label, a, b in zip(labels, per_bin, ref_bins)
    ]
    diff_all = _interval("all", overall[0] - ref_all[0], overall[1] - ref_all[1], min(overall[2], ref_all[2]),
                         min(overall[3], ref_all[3]), level)
    return MethodIntervals(method=method, condition=condition, by_distance=tuple(rows), overall=total,
                           versus=reference[0], difference_by_distance=tuple(diff_rows), difference_overall=diff_all)


def report_intervals(
    nominal: Mapping[str, MethodResult],
    samples: EvalSet,
    reference: str | None,
    conditions: Mapping[tuple[str, str], tuple[MethodResult, EvalSet]] = {},
) -> tuple[MethodIntervals, ...]:
    """Intervals of every nominal method (each with its paired difference to `reference`) and of every method
    scored under a robustness condition ((condition, method) -> (result, the frames it was scored on))."""
    ref = nominal.get(reference) if reference else None
    out = []
    for name, result in nominal.items():
        versus = None if ref is None or name == reference else (str(reference), ref.errors.euclidean_m)
        out.append(method_intervals(name, result.errors.euclidean_m, samples.scenario_id, samples.dtt_nm,
                                    reference=versus))
    for (condition, name), (result, subset) in conditions.items():
        out.append(method_intervals(name, result.errors.euclidean_m, subset.scenario_id, subset.dtt_nm, condition))
    return tuple(out)
