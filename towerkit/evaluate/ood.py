"""Out-of-distribution conditions (issue 17): the same test scenarios flown off the simulator's nominal approach.

A learned estimator can learn the simulator's nominal path (centreline, glide path, speed schedule) as a prior; a
real approach flies a few metres to tens of metres off it, faster or slower, in wind. An OOD condition is a name and
a dict of `ApproachConfig` overrides applied to the benchmark dataset's approach; the test scenarios are re-flown
with it (same scenario seeds, so the same detector-noise streams and times of day: only the flown path differs) and
every method is scored per distance bin. The checks are the issue's "done when": the reference model's mean error
in every bin within `RATIO_LIMIT` x its nominal mean, and at or below the geometric baseline's.

Pure: conditions, the result models and the checks; towerkit.workflows.ood simulates and scores.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from towerkit.evaluate.bootstrap import MethodIntervals
from towerkit.evaluate.stats import BIN_EDGES_NM, bin_labels
from towerkit.sim.flight.trajectory import ApproachConfig

#: The learned model's OOD mean may be at most this many times its nominal mean in a bin.
RATIO_LIMIT = 1.5


class OodCondition(BaseModel):
    """One condition: `overrides` are ApproachConfig fields (name -> value) replacing the dataset's."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    overrides: dict[str, Any]
    note: str = ""


def _c(name: str, note: str, **overrides: Any) -> OodCondition:
    return OodCondition(name=name, overrides=overrides, note=note)


#: The benchmark's conditions (issue 17 item 3), flown with the as-flown simulator's fields (issue 17 item 1); an
#: ApproachConfig that lacks a field skips the condition and says so.
DEFAULT_CONDITIONS: tuple[OodCondition, ...] = (
    *(_c(f"lateral {d:+g} m", "held off the centreline over the whole approach (+ = runway +cross side)",
         lateral_offset_m=float(d)) for d in (30, -30, 60, -60, 150, -150)),
    *(_c(f"vertical {d:+g} m", "held off the glide path over the whole approach (+ = high)", vertical_offset_m=float(d))
      for d in (10, -10, 30, -30)),
    *(_c(f"crosswind {d:+g} kt", "steady crosswind (crab angle, drift corrected)", crosswind_kt=(float(d), float(d)))
      for d in (25, -25)),
    *(_c(f"speed {d:+g} kt", "added to the speed schedule", speed_offset_kt=float(d)) for d in (20, -20)),
    _c("straight-in only", "every approach a straight-in (no localizer intercept)", family="straight_in"),
    _c("intercept only", "every approach a localizer intercept", family="intercept"),
)
#: `benchmark paper --quick`: one condition of each kind.
QUICK_CONDITIONS: tuple[OodCondition, ...] = tuple(
    c for c in DEFAULT_CONDITIONS if c.name in ("lateral +60 m", "vertical +30 m", "crosswind +25 kt", "straight-in only"))


def condition_approach(base: ApproachConfig, condition: OodCondition) -> ApproachConfig | str:
    """`base` with the condition's overrides (validated), or the reason the condition cannot be flown here."""
    missing = [name for name in condition.overrides if name not in ApproachConfig.model_fields]
    if missing:
        return (f"skipped: this towerkit's ApproachConfig has no field {', '.join(missing)} (the simulator cannot fly "
                "this condition)")
    try:
        return ApproachConfig.model_validate({**base.model_dump(), **condition.overrides})
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        return f"skipped: ApproachConfig.{where}: {first['msg']}"


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class OodBin(_Frozen):
    """One distance bin of one condition: the reference model's mean, its nominal mean, the geometric baseline's mean
    under the condition, and the two checks (None where a mean is undefined)."""

    bin_label: str
    bin_nm: float
    learned_m: float | None
    nominal_m: float | None
    geometric_m: float | None
    ratio_to_nominal: float | None
    within_1_5x_nominal: bool | None
    at_or_below_geometric: bool | None
    #: The per-frame Cramer-Rao bound's mean error (an efficient unbiased estimator, no prior) under the condition,
    #: and its ratio to the nominal bound: where the geometry itself degrades, no estimator keeps its nominal error.
    bound_m: float | None = None
    bound_ratio_to_nominal: float | None = None


class OodConditionResult(_Frozen):
    """One condition: scored (methods' per-bin means with approach-bootstrap intervals, and the checks) or skipped
    (with the reason)."""

    condition: str
    overrides: dict[str, Any]
    note: str = ""
    status: Literal["scored", "skipped"]
    reason: str = ""
    data_dir: str | None = None
    methods: tuple[MethodIntervals, ...] = ()
    bins: tuple[OodBin, ...] = ()
    within_1_5x_nominal: bool | None = None
    at_or_below_geometric: bool | None = None
    seconds: float = 0.0

    def method(self, name: str) -> MethodIntervals | None:
        return next((m for m in self.methods if m.method == name), None)


class OodReport(_Frozen):
    """metrics.json `ood`: the nominal rows, every condition, and the summary checks over the scored conditions."""

    reference_method: str
    geometric_method: str
    ratio_limit: float = RATIO_LIMIT
    nominal: tuple[MethodIntervals, ...]
    conditions: tuple[OodConditionResult, ...]
    within_1_5x_nominal: bool | None = None
    at_or_below_geometric: bool | None = None
    seconds: float = 0.0

    def condition(self, name: str) -> OodConditionResult | None:
        return next((c for c in self.conditions if c.condition == name), None)

    def nominal_method(self, name: str) -> MethodIntervals | None:
        return next((m for m in self.nominal if m.method == name), None)


def _all(values: Sequence[bool | None]) -> bool | None:
    measured = [v for v in values if v is not None]
    return all(measured) if measured else None


def _mean(row: MethodIntervals | None, label: str) -> float | None:
    group = None if row is None else next((g for g in row.by_distance if g.label == label), None)
    return None if group is None else group.mean


def ood_bins(learned: MethodIntervals, nominal: MethodIntervals | None, geometric: MethodIntervals | None,
             ratio_limit: float = RATIO_LIMIT, edges_nm: Sequence[float] = BIN_EDGES_NM,
             bound: Mapping[str, float | None] | None = None,
             nominal_bound: Mapping[str, float | None] | None = None) -> tuple[OodBin, ...]:
    """The per-bin checks of one condition from the three rows' means; `bound` / `nominal_bound`: bin label -> the
    bound's mean error under the condition / nominally (reported beside the checks, not part of them)."""
    out = []
    for label, edge in zip(bin_labels(edges_nm), edges_nm[1:]):
        ours, base, geo = _mean(learned, label), _mean(nominal, label), _mean(geometric, label)
        ratio = None if ours is None or base is None or base <= 0.0 else ours / base
        crb, crb_nominal = (bound or {}).get(label), (nominal_bound or {}).get(label)
        out.append(OodBin(
            bin_label=label, bin_nm=float(edge), learned_m=ours, nominal_m=base, geometric_m=geo, ratio_to_nominal=ratio,
            within_1_5x_nominal=None if ours is None or base is None else ours <= ratio_limit * base,
            at_or_below_geometric=None if ours is None or geo is None else ours <= geo,
            bound_m=crb, bound_ratio_to_nominal=None if crb is None or not crb_nominal else crb / crb_nominal,
        ))
    return tuple(out)


def scored_condition(condition: OodCondition, methods: Sequence[MethodIntervals], nominal: Mapping[str, MethodIntervals],
                     reference: str, geometric: str, data_dir: str, seconds: float,
                     ratio_limit: float = RATIO_LIMIT, bound: Mapping[str, float | None] | None = None,
                     nominal_bound: Mapping[str, float | None] | None = None) -> OodConditionResult:
    """A scored condition with its checks (the reference row against its nominal row and the geometric row)."""
    by_name = {m.method: m for m in methods}
    bins = () if reference not in by_name else ood_bins(by_name[reference], nominal.get(reference),
                                                        by_name.get(geometric), ratio_limit, bound=bound,
                                                        nominal_bound=nominal_bound)
    return OodConditionResult(
        condition=condition.name, overrides=condition.overrides, note=condition.note, status="scored",
        data_dir=data_dir, methods=tuple(methods), bins=bins,
        within_1_5x_nominal=_all([b.within_1_5x_nominal for b in bins]),
        at_or_below_geometric=_all([b.at_or_below_geometric for b in bins]), seconds=round(seconds, 2))


def skipped_condition(condition: OodCondition, reason: str) -> OodConditionResult:
    return OodConditionResult(condition=condition.name, overrides=condition.overrides, note=condition.note,
                              status="skipped", reason=reason)


def ood_report(nominal: Sequence[MethodIntervals], conditions: Sequence[OodConditionResult], reference: str,
               geometric: str, seconds: float, ratio_limit: float = RATIO_LIMIT) -> OodReport:
    """The section with the summary checks over the scored conditions (None when none was scored)."""
    return OodReport(
        reference_method=reference, geometric_method=geometric, ratio_limit=ratio_limit, nominal=tuple(nominal),
        conditions=tuple(conditions), within_1_5x_nominal=_all([c.within_1_5x_nominal for c in conditions]),
        at_or_below_geometric=_all([c.at_or_below_geometric for c in conditions]), seconds=round(seconds, 2))

