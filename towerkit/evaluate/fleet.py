"""Mixed fleets (issue 17 item 4): Table II per aircraft type, with and without the type input.

A tower sees many types, and a box reads range through the aircraft's size. The fleet stage re-flies the test
scenarios once per type of the mix (same seeds: the same paths, times of day and noise streams; only the airframe
differs) and scores, per type and distance bin:
- the single-type reference model with the type input (box width and height scaled by the span and
  height ratios, `Positioner.size_scale`);
- the same model without it (a wide-body read as the trained type: how wrong a size prior is);
- a model trained on the mixed fleet without any type input (it must read the size from the views' geometry);
- the geometric baseline, which sizes each aircraft by its true type (it is told the type).
The check (issue 17's "done when"): without the type input, no type and no bin worse than `FLEET_RATIO_LIMIT` x the
single-type figure, the single-type model trained with the same schedule on its own type's nominal test.

Over time (when the suite tracks): the box EKF with the type (seeded by the reference + type input, the type's hull)
and the box EKF without it (seeded by the fleet-trained model: a bank of filters, one per hull of the fleet's type
classes, each with a span-height size state whose prior is the fleet mix's, the output the member whose boxes fit
best: towerkit.track.box_ekf.HullBank, towerkit.evaluate.box_ekf.fleet_hull_bank); the tracked check holds the
second within the same ratio of the first. Beside them each bin carries the per-frame Cramer-Rao bound with the
type known, with the size unknown and no prior, and with the fleet prior (towerkit.evaluate.size_bound), and the
bound over time: how far the per-frame check is from what any estimator without a trajectory prior could reach.

Pure: the result models and the checks; towerkit.workflows.fleet simulates, trains and scores.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from pydantic import BaseModel, ConfigDict

from towerkit.evaluate.bootstrap import MethodIntervals
from towerkit.evaluate.stats import BIN_EDGES_NM, bin_labels
from towerkit.geo.bins import distance_bin_index

#: Without the type input, a type's mean may be at most this many times the single-type figure in a bin.
FLEET_RATIO_LIMIT = 2.0

if TYPE_CHECKING:
    from towerkit.evaluate.result import Check


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class FleetBin(_Frozen):
    """One distance bin of one type: the no-type model's mean, the single-type figure and their ratio."""

    bin_label: str
    bin_nm: float
    without_type_m: float | None
    with_type_m: float | None
    single_type_m: float | None
    ratio_to_single_type: float | None
    within_limit: bool | None
    #: The same two rows on the frames both cameras detected (triangulated): where the type is unknown and one
    #: camera alone sees the aircraft, its range rests on a size the model cannot know (the measured cause of a miss).
    without_type_two_cameras_m: float | None = None
    single_type_two_cameras_m: float | None = None
    ratio_two_cameras: float | None = None
    #: Share of this type's frames (in the bin) that only one camera detected.
    one_camera_share: float | None = None
    #: Over time: the box EKF without the type (size state, fleet-model seeds) and with it, their ratio and the check.
    tracked_without_type_m: float | None = None
    tracked_with_type_m: float | None = None
    tracked_ratio: float | None = None
    tracked_within_limit: bool | None = None
    #: Per-frame Cramer-Rao bound, mean error of an efficient estimator (m, no trajectory prior): the type known; the
    #: size unknown without a prior (None when a frame is unbounded: one camera; the unbounded share and the mean on
    #: two-camera frames beside it); the size unknown with the fleet mix's log-span prior, and its ratio to the
    #: single-type figure (above the limit: no unbiased per-frame estimator without a trajectory prior meets the
    #: check); the same two on the nominal vertical profile; and over time (posterior bound, the test approaches'
    #: own motion) with the type known and with the size unknown (fleet prior).
    bound_known_m: float | None = None
    bound_no_prior_m: float | None = None
    bound_no_prior_unbounded_share: float | None = None
    bound_no_prior_two_cameras_m: float | None = None
    bound_fleet_prior_m: float | None = None
    bound_fleet_prior_ratio_to_single_type: float | None = None
    bound_known_profile_m: float | None = None
    bound_fleet_prior_profile_m: float | None = None
    posterior_bound_known_m: float | None = None
    posterior_bound_fleet_prior_m: float | None = None


class FleetTypeResult(_Frozen):
    """One type's test flights: every method's per-bin means with approach-bootstrap intervals, and the check."""

    aircraft: str
    type_class: str
    span_m: float
    #: the type input's (width, height) box factors for the reference model (trained type's span and height / this
    #: type's)
    size_scale: tuple[float, float]
    data_dir: str
    methods: tuple[MethodIntervals, ...]
    bins: tuple[FleetBin, ...]
    within_limit: bool | None
    seconds: float = 0.0
    #: every bin's tracked check (None: no tracked rows)
    tracked_within_limit: bool | None = None

    def method(self, name: str) -> MethodIntervals | None:
        return next((m for m in self.methods if m.method == name), None)


class FleetReport(_Frozen):
    """metrics.json `fleet`: the mix, the runs, the single-type rows and every type's table."""

    mix: dict[str, float]
    trained_aircraft: str
    training_data_dir: str
    fleet_run_dir: str
    #: method names of the rows
    with_type_method: str
    without_type_method: str
    fleet_method: str
    geometric_method: str
    #: the single-type model whose nominal row is the check's reference (same schedule as the fleet model)
    single_type_method: str
    ratio_limit: float = FLEET_RATIO_LIMIT
    single_type: tuple[MethodIntervals, ...]
    types: tuple[FleetTypeResult, ...]
    within_limit: bool | None = None
    seconds: float = 0.0
    #: the tracked rows (None: not tracked) and the check over them
    tracked_with_type_method: str | None = None
    tracked_without_type_method: str | None = None
    tracked_within_limit: bool | None = None
    #: the size prior of the no-type track and of the bound: mean span (m) and log-span spread of the fleet's
    #: training split (train/fit.py's fleet_size_spread)
    size_prior_span_m: float | None = None
    size_prior_sigma: float | None = None
    #: the no-type track's size state and its prior, in words
    tracked_size_state: str | None = None

    def type_result(self, code: str) -> FleetTypeResult | None:
        return next((t for t in self.types if t.aircraft == code), None)


def _mean(row: MethodIntervals | None, label: str) -> float | None:
    group = None if row is None else next((g for g in row.by_distance if g.label == label), None)
    return None if group is None else group.mean


def _all(values: Sequence[bool | None]) -> bool | None:
    measured = [v for v in values if v is not None]
    return all(measured) if measured else None


def fleet_bins(without_type: MethodIntervals | None, with_type: MethodIntervals | None,
               single_type: MethodIntervals | None, limit: float = FLEET_RATIO_LIMIT,
               edges_nm: Sequence[float] = BIN_EDGES_NM,
               two_cameras: Mapping[str, tuple[float | None, float | None, float | None]] | None = None,
               tracked_without_type: MethodIntervals | None = None, tracked_with_type: MethodIntervals | None = None,
               bounds: Mapping[str, Mapping[str, float | None]] | None = None,
               ) -> tuple[FleetBin, ...]:
    """Per bin: the no-type row against the single-type row (None where a mean is undefined); `two_cameras`: bin
    label -> (no-type mean on two-camera frames, single-type mean on its two-camera frames, one-camera share);
    the tracked rows against each other; `bounds`: bin label -> towerkit.evaluate.size_bound.type_bound_bins."""
    out = []
    for label, edge in zip(bin_labels(edges_nm), edges_nm[1:]):
        ours, typed, single = _mean(without_type, label), _mean(with_type, label), _mean(single_type, label)
        ratio = None if ours is None or single is None or single <= 0.0 else ours / single
        ours2, single2, share = (two_cameras or {}).get(label, (None, None, None))
        t_ours, t_typed = _mean(tracked_without_type, label), _mean(tracked_with_type, label)
        t_ratio = None if t_ours is None or t_typed is None or t_typed <= 0.0 else t_ours / t_typed
        bound = dict((bounds or {}).get(label, {}))
        fleet_bound = bound.get("fleet_prior_m")
        out.append(FleetBin(bin_label=label, bin_nm=float(edge), without_type_m=ours, with_type_m=typed,
                            single_type_m=single, ratio_to_single_type=ratio,
                            within_limit=None if ratio is None else ratio <= limit,
                            without_type_two_cameras_m=ours2, single_type_two_cameras_m=single2,
                            ratio_two_cameras=None if ours2 is None or not single2 else ours2 / single2,
                            one_camera_share=share,
                            tracked_without_type_m=t_ours, tracked_with_type_m=t_typed, tracked_ratio=t_ratio,
                            tracked_within_limit=None if t_ratio is None else t_ratio <= limit,
                            bound_known_m=bound.get("known_m"), bound_no_prior_m=bound.get("no_prior_m"),
                            bound_no_prior_unbounded_share=bound.get("no_prior_unbounded_share"),
                            bound_no_prior_two_cameras_m=bound.get("no_prior_two_cameras_m"),
                            bound_fleet_prior_m=fleet_bound,
                            bound_fleet_prior_ratio_to_single_type=(
                                None if fleet_bound is None or not single else fleet_bound / single),
                            bound_known_profile_m=bound.get("known_profile_m"),
                            bound_fleet_prior_profile_m=bound.get("fleet_prior_profile_m"),
                            posterior_bound_known_m=bound.get("posterior_known_m"),
                            posterior_bound_fleet_prior_m=bound.get("posterior_fleet_prior_m")))
    return tuple(out)


def two_camera_means(errors_m: np.ndarray, n_cameras: np.ndarray, dtt_nm: np.ndarray,
                     edges_nm: Sequence[float] = BIN_EDGES_NM) -> dict[str, tuple[float | None, float]]:
    """Bin label -> (mean error on the frames both cameras detected, share of frames one camera detected)."""
    index = distance_bin_index(dtt_nm, edges_nm)
    out: dict[str, tuple[float | None, float]] = {}
    for k, label in enumerate(bin_labels(edges_nm)):
        rows = index == k
        both = rows & (n_cameras >= 2) & np.isfinite(errors_m)
        out[label] = (float(errors_m[both].mean()) if both.any() else None,
                      float((rows & (n_cameras == 1)).sum() / max(int(rows.sum()), 1)))
    return out


def fleet_type_result(aircraft: str, type_class: str, span_m: float, size_scale: tuple[float, float], data_dir: str,
                      methods: Sequence[MethodIntervals], without_type: str, with_type: str,
                      single_type: MethodIntervals | None, seconds: float,
                      two_cameras: Mapping[str, tuple[float | None, float | None, float | None]] | None = None,
                      tracked: tuple[str, str] | None = None,
                      bounds: Mapping[str, Mapping[str, float | None]] | None = None,
                      ) -> FleetTypeResult:
    """`tracked`: (no-type tracked method, with-type tracked method) names among `methods`."""
    by_name = {m.method: m for m in methods}
    t_without, t_with = (None, None) if tracked is None else (by_name.get(tracked[0]), by_name.get(tracked[1]))
    bins = fleet_bins(by_name.get(without_type), by_name.get(with_type), single_type, two_cameras=two_cameras,
                      tracked_without_type=t_without, tracked_with_type=t_with, bounds=bounds)
    return FleetTypeResult(aircraft=aircraft, type_class=type_class, span_m=span_m, size_scale=size_scale,
                           data_dir=data_dir, methods=tuple(methods), bins=bins,
                           within_limit=_all([b.within_limit for b in bins]), seconds=round(seconds, 2),
                           tracked_within_limit=_all([b.tracked_within_limit for b in bins]))


def fleet_report(mix: Mapping[str, float], trained_aircraft: str, training_data_dir: str, fleet_run_dir: str,
                 names: Mapping[str, str], single_type: Sequence[MethodIntervals], types: Sequence[FleetTypeResult],
                 seconds: float, size_prior: tuple[float, float] | None = None,
                 tracked_size_state: str | None = None) -> FleetReport:
    """`names`: with_type, without_type, fleet, geometric, single_type -> method name (and, when tracked,
    tracked_with_type, tracked_without_type); `size_prior`: (mean span m, log-span sigma)."""
    return FleetReport(
        mix=dict(mix), trained_aircraft=trained_aircraft, training_data_dir=training_data_dir,
        fleet_run_dir=fleet_run_dir, with_type_method=names["with_type"], without_type_method=names["without_type"],
        fleet_method=names["fleet"], geometric_method=names["geometric"], single_type_method=names["single_type"],
        single_type=tuple(single_type), types=tuple(types), within_limit=_all([t.within_limit for t in types]),
        seconds=round(seconds, 2), tracked_with_type_method=names.get("tracked_with_type"),
        tracked_without_type_method=names.get("tracked_without_type"),
        tracked_within_limit=_all([t.tracked_within_limit for t in types]),
        size_prior_span_m=None if size_prior is None else float(size_prior[0]),
        size_prior_sigma=None if size_prior is None else float(size_prior[1]),
        tracked_size_state=tracked_size_state if names.get("tracked_without_type") else None)


def fleet_check(report: FleetReport) -> "Check":
    """The report check: without the type input, every type and bin within the limit of the single-type figure."""
    from towerkit.evaluate.result import Check

    failed = [f"{t.aircraft} ({', '.join(f'{b.bin_nm:g} NM x{b.ratio_to_single_type:.2f}' for b in t.bins if b.within_limit is False)})"
              for t in report.types if t.within_limit is False]
    bound = [b.bound_fleet_prior_ratio_to_single_type for t in report.types for b in t.bins
             if b.bound_fleet_prior_ratio_to_single_type is not None]
    reach = (f"; the per-frame bound with the size unknown (fleet prior, no trajectory prior) is "
             f"x{min(bound):.2f}-x{max(bound):.2f} the single-type figure" if bound else "")
    return Check(
        name=f"mixed fleet without the type input within {report.ratio_limit:g}x the single-type figure, every type and bin",
        passed=report.within_limit,
        detail=f"{len(report.types)} types; " + (f"fails: {'; '.join(failed)}" if failed else "no failing bin") + reach)


def fleet_tracked_check(report: FleetReport) -> "Check | None":
    """The tracked variant: the box EKF without the type (size estimated) within the limit of the box EKF with the
    type, every type and bin (None without tracked rows)."""
    from towerkit.evaluate.result import Check

    if report.tracked_without_type_method is None:
        return None
    failed = [f"{t.aircraft} ({', '.join(f'{b.bin_nm:g} NM x{b.tracked_ratio:.2f}' for b in t.bins if b.tracked_within_limit is False)})"
              for t in report.types if t.tracked_within_limit is False]
    worst = [b.tracked_ratio for t in report.types for b in t.bins if b.tracked_ratio is not None]
    return Check(
        name=(f"mixed fleet tracked: '{report.tracked_without_type_method}' within {report.ratio_limit:g}x "
              f"'{report.tracked_with_type_method}', every type and bin"),
        passed=report.tracked_within_limit,
        detail=f"{len(report.types)} types; " + (f"fails: {'; '.join(failed)}" if failed else "no failing bin")
        + (f"; worst x{max(worst):.2f}" if worst else ""))


FLEET_NOTE = (
    "Mixed fleet (towerkit.workflows.fleet): the test scenarios re-flown once per type of the mix ({mix}); same "
    "seeds, so the same paths, times of day and noise streams. '{with_type}' scales each box's width and height by "
    "the span and height ratios to {trained} (the type from the flight plan); '{without_type}' reads every type as "
    "{trained}; '{fleet}' was trained on the mix (same schedule as '{single}') and is told nothing; the geometric "
    "baseline is told the type. Check: "
    "'{fleet}' within {limit:g}x of '{single}' on its own type's nominal test, every type and bin."
)


def fleet_section(report: "Any") -> list[str]:
    """report.md's "Mixed fleet" section (empty without one)."""
    from towerkit.evaluate.report import _f, _table
    from towerkit.evaluate.stats import bin_title

    fleet = getattr(report, "fleet", None)
    if fleet is None:
        return []
    mark = {True: "yes", False: "**no**", None: "-"}
    labels = [b.bin_label for b in fleet.types[0].bins] if fleet.types else []
    lines = ["## Mixed fleet", "", FLEET_NOTE.format(
        mix=", ".join(f"{k} {v:g}" for k, v in fleet.mix.items()), with_type=fleet.with_type_method,
        without_type=fleet.without_type_method, trained=fleet.trained_aircraft, fleet=fleet.fleet_method,
        single=fleet.single_type_method, limit=fleet.ratio_limit), ""]
    head = ["type", "method"] + [bin_title(label) for label in labels] + ["all"]
    rows = [[f"{fleet.trained_aircraft} nominal", m.method] + [_f(g.mean) for g in m.by_distance] + [_f(m.overall.mean)]
            for m in fleet.single_type]
    for t in fleet.types:
        for m in t.methods:
            rows.append([f"{t.aircraft} ({t.type_class}, {t.span_m:.1f} m)", m.method]
                        + [_f(g.mean) for g in m.by_distance] + [_f(m.overall.mean)])
    lines += [_table(head, rows), ""]
    check_head = ["type"] + [bin_title(label) for label in labels] + [f"<= {fleet.ratio_limit:g}x"]
    check_rows = [[t.aircraft] + [f"{_f(b.without_type_m)} / {_f(b.single_type_m)} (x{_f(b.ratio_to_single_type, 2)})"
                                  for b in t.bins] + [mark[t.within_limit]] for t in fleet.types]
    lines += [f"'{fleet.fleet_method}' / '{fleet.single_type_method}' nominal, mean Euclidean error (m):", "",
              _table(check_head, check_rows), ""]
    two_head = ["type"] + [bin_title(label) for label in labels]
    def two(b: FleetBin) -> str:
        share = None if b.one_camera_share is None else 100.0 * b.one_camera_share
        return (f"{_f(b.without_type_two_cameras_m)} / {_f(b.single_type_two_cameras_m)} "
                f"(x{_f(b.ratio_two_cameras, 2)}; {_f(share, 0)} % one camera)")

    two_rows = [[t.aircraft] + [two(b) for b in t.bins] for t in fleet.types]
    lines += ["The same on the frames both cameras detected (the two rays triangulate the range; a frame one camera "
              "alone saw reads range from a size the model is not told), and the share of one-camera frames:", "",
              _table(two_head, two_rows), ""]
    if fleet.tracked_without_type_method is not None:
        rows_t = [[t.aircraft] + [f"{_f(b.tracked_without_type_m)} / {_f(b.tracked_with_type_m)} (x{_f(b.tracked_ratio, 2)})"
                                  for b in t.bins] + [mark[t.tracked_within_limit]] for t in fleet.types]
        state = fleet.tracked_size_state or (f"size prior {_f(fleet.size_prior_span_m)} m span, log-span sigma "
                                             f"{_f(fleet.size_prior_sigma, 3)}")
        lines += [f"Over time: '{fleet.tracked_without_type_method}' (hull of {fleet.trained_aircraft}; {state}) / "
                  f"'{fleet.tracked_with_type_method}', mean Euclidean error (m):", "", _table(check_head, rows_t), ""]
    if fleet.types and fleet.types[0].bins and fleet.types[0].bins[0].bound_known_m is not None:
        def bound(b: FleetBin) -> str:
            none = "unbounded" if b.bound_no_prior_m is None else _f(b.bound_no_prior_m)
            return (f"{_f(b.bound_known_m)} / {none} / {_f(b.bound_fleet_prior_m)} "
                    f"(x{_f(b.bound_fleet_prior_ratio_to_single_type, 2)}); profile {_f(b.bound_known_profile_m)} / "
                    f"{_f(b.bound_fleet_prior_profile_m)}; over time {_f(b.posterior_bound_known_m, 2)} / "
                    f"{_f(b.posterior_bound_fleet_prior_m, 2)}")

        lines += ["Cramer-Rao bound (mean error of an efficient estimator, m): type known / size unknown, no prior "
                  "(one-camera frames unbounded) / size unknown, fleet prior (its ratio to the single-type figure); "
                  "the same known / fleet prior on the nominal vertical profile; over time (posterior bound) known / "
                  "fleet prior. A ratio above the limit: no unbiased per-frame estimator without a trajectory prior "
                  "meets the check.", "", _table(two_head, [[t.aircraft] + [bound(b) for b in t.bins]
                                                             for t in fleet.types]), ""]
    return lines


__all__ = ["FLEET_NOTE", "fleet_section", "FLEET_RATIO_LIMIT", "FleetBin", "FleetReport", "FleetTypeResult", "fleet_bins", "fleet_check", "fleet_tracked_check",
           "fleet_report", "fleet_type_result"]
