"""The frozen result of an evaluation: what metrics.json holds and report.md is rendered from.

One `EvaluationReport` per run: the nominal methods (learned model(s), geometric multi-view, monocular per camera),
the per-frame Cramer-Rao bound per distance bin, the robustness conditions, and the comparison with the paper's
Table II. NaN never reaches the JSON: undefined numbers are null.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

from towerkit import __version__
from towerkit.evaluate.bootstrap import MethodIntervals
from towerkit.evaluate.bound import BoundBin
from towerkit.evaluate.accuracy import MethodMetrics
from towerkit.evaluate.box_scale import BoxScaleReport
from towerkit.evaluate.ood import OodReport
from towerkit.evaluate.fleet import FleetReport
from towerkit.evaluate.paper import PAPER_MAPE_PCT, PAPER_TABLE_II, paper_row
from towerkit.evaluate.stats import BIN_EDGES_NM, bin_labels
from towerkit.evaluate.video import VideoReport

SCHEMA_VERSION = 1

ConditionKind = Literal["camera_missing", "miscalibration", "noise", "pose_drift"]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ConditionResult(_Frozen):
    """One robustness condition and every method scored under it."""

    condition: str
    kind: ConditionKind
    methods: tuple[MethodMetrics, ...]
    note: str = ""


class PaperCheck(_Frozen):
    """One Table II row: the paper's Euclidean error, ours, and what the bound says about both.

    `paper_below_bound`: the paper's RMS horizontal error (sqrt(mean^2 + std^2)) is below the RMS bound of our
    geometry, i.e. no unbiased per-frame estimator can reach it here; `paper_below_profile_bound`: not even one that
    knows the aircraft flies the nominal vertical profile exactly; `paper_below_path_bound`: not even one that knows
    it flies the nominal path (centreline and profile) exactly.
    """

    bin_label: str
    bin_nm: float
    paper_euclidean_mean_m: float
    paper_euclidean_std_m: float
    paper_euclidean_rms_m: float
    ours_euclidean_mean_m: float | None
    ours_euclidean_rms_m: float | None
    bound_horizontal_rms_m: float | None
    bound_profile_rms_m: float | None
    bound_path_rms_m: float | None = None
    paper_below_bound: bool | None
    paper_below_profile_bound: bool | None
    paper_below_path_bound: bool | None = None
    ours_at_or_below_paper: bool | None


class Check(_Frozen):
    """One acceptance check of the benchmark, measured (None: not measurable in this run)."""

    name: str
    passed: bool | None
    detail: str


class EvaluationReport(_Frozen):
    """Everything one evaluation measured (metrics.json)."""

    schema_version: int = SCHEMA_VERSION
    towerkit_version: str = __version__
    title: str = "towerkit evaluation"
    dataset: dict[str, Any]
    model: dict[str, Any] = {}
    noise: dict[str, Any]
    reference_method: str | None = None
    nominal: tuple[MethodMetrics, ...]
    bound: tuple[BoundBin, ...] = ()
    bound_by_camera_count: dict[str, tuple[BoundBin, ...]] = {}
    #: The posterior Cramer-Rao bound over time (towerkit.evaluate.posterior_bound) per motion model ("trajectories":
    #: spectral density measured from the test approaches; "track filter": the filter's own), and those densities.
    posterior_bound: dict[str, tuple[BoundBin, ...]] = {}
    posterior_bound_psd: dict[str, tuple[float, float, float]] = {}
    robustness: tuple[ConditionResult, ...] = ()
    paper_checks: tuple[PaperCheck, ...] = ()
    #: The reference model through the causal track filter (not the paper's per-frame method) and its Table II rows.
    tracked_method: str | None = None
    tracked_paper_checks: tuple[PaperCheck, ...] = ()
    checks: tuple[Check, ...] = ()
    #: Approach-bootstrap 95 % intervals of the mean Euclidean error per bin (towerkit.evaluate.bootstrap).
    intervals: tuple[MethodIntervals, ...] = ()
    #: Where the track filter's sigma table came from (validation metrics of the run, or the default; never test).
    tracker_sigma_source: str | None = None
    #: The benchmark protocol: seed, its role ("master": no choice was made on it; "development"), and so on.
    protocol: dict[str, Any] = {}
    #: Per training run: its directory, planned schedule, epochs run and frame-sets seen (the training budget).
    runs: dict[str, dict[str, Any]] = {}
    #: Out-of-distribution conditions (towerkit.workflows.ood): the test scenarios re-flown off the nominal approach.
    ood: OodReport | None = None
    #: Mixed fleet (towerkit.workflows.fleet): Table II per aircraft type, with and without the type input.
    fleet: FleetReport | None = None
    #: Box-scale sensitivity (towerkit.workflows.box_scale): test boxes scaled in width / height, before and after
    #: the fitted per-camera correction.
    box_scale: BoxScaleReport | None = None
    #: The video Table II (towerkit.workflows.video): the reference model on a detector's boxes in rendered frames
    #: and on the oracle's, per frame and tracked, the detector's box errors and the stage's times.
    video: VideoReport | None = None
    paper_mape_pct: float = PAPER_MAPE_PCT
    timings_s: dict[str, float] = {}
    notes: tuple[str, ...] = ()

    def method(self, name: str) -> MethodMetrics | None:
        return next((m for m in self.nominal if m.method == name), None)

    def interval(self, method: str, condition: str = "") -> MethodIntervals | None:
        return next((i for i in self.intervals if i.method == method and i.condition == condition), None)

    def to_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), indent=2, allow_nan=False) + "\n"


def paper_checks(ours: MethodMetrics | None, bound: tuple[BoundBin, ...]) -> tuple[PaperCheck, ...]:
    """Compare our reference method and the bound with the paper, bin by bin (Table II rows)."""
    checks = []
    for label, edge in zip(bin_labels(BIN_EDGES_NM), BIN_EDGES_NM[1:]):
        paper = paper_row(edge)
        if paper is None:
            continue
        group = None if ours is None else ours.bin(edge)
        b = next((row for row in bound if row.label == label), None)
        mean = None if group is None else group.euclidean_m.mean
        rms = None if group is None else group.euclidean_m.rms
        bound_rms = None if b is None else b.horizontal_rms_m
        known_rms = None if b is None else b.horizontal_rms_profile_m
        path_rms = None if b is None else b.horizontal_rms_path_m
        checks.append(PaperCheck(
            bin_label=label,
            bin_nm=edge,
            paper_euclidean_mean_m=paper.euclidean_m[0],
            paper_euclidean_std_m=paper.euclidean_m[1],
            paper_euclidean_rms_m=paper.euclidean_rms_m,
            ours_euclidean_mean_m=mean,
            ours_euclidean_rms_m=rms,
            bound_horizontal_rms_m=bound_rms,
            bound_profile_rms_m=known_rms,
            bound_path_rms_m=path_rms,
            paper_below_bound=None if bound_rms is None else paper.euclidean_rms_m < bound_rms,
            paper_below_profile_bound=None if known_rms is None else paper.euclidean_rms_m < known_rms,
            paper_below_path_bound=None if path_rms is None else paper.euclidean_rms_m < path_rms,
            ours_at_or_below_paper=None if mean is None else mean <= paper.euclidean_m[0],
        ))
    return tuple(checks)


def _mean(metrics: MethodMetrics | None, edge: float | None = None) -> float | None:
    if metrics is None:
        return None
    group = metrics.overall if edge is None else metrics.bin(edge)
    return None if group is None else group.euclidean_m.mean


def acceptance_checks(
    reference: MethodMetrics | None,
    baselines: tuple[MethodMetrics, ...],
    robustness: tuple[ConditionResult, ...],
    checks: tuple[PaperCheck, ...],
    far_bins_nm: tuple[float, ...] = (6.0, 8.0, 10.0),
    tracked: tuple[PaperCheck, ...] = (),
) -> tuple[Check, ...]:
    """The benchmark's checks on the reference (learned) model, by mean Euclidean error: it beats every baseline in
    the far bins, it is at or below the paper's Table II in every bin (per frame, the paper's method; and, when
    `tracked` rows are given, through the track filter), and it beats the geometric baseline under 0.5 deg
    descriptor errors (every pattern; not measured when no model was trained on the wrong descriptors)."""
    if reference is None:
        return ()
    out = []
    parts, ok = [], True
    for edge in far_bins_nm:
        ours = _mean(reference, edge)
        best = min((v for v in (_mean(b, edge) for b in baselines) if v is not None), default=None)
        if ours is None or best is None:
            ok = False if ours is None else ok
            continue
        parts.append(f"{edge:g} NM: {ours:.1f} vs best baseline {best:.1f} m")
        ok &= ours < best
    out.append(Check(name=f"learned beats every baseline at {', '.join(f'{e:g}' for e in far_bins_nm)} NM",
                     passed=ok if parts else None, detail="; ".join(parts)))
    out.append(_table_ii_check("learned at or below the paper's Table II (Euclidean mean) in every bin", checks))
    if tracked:
        out.append(_table_ii_check("learned + track filter at or below the paper's Table II in every bin", tracked))
    runs = [c for c in robustness if c.kind == "miscalibration" and c.condition.startswith("miscalibration 0.5 deg")]
    parts, ok = [], True
    for c in runs:  # the learned row is a model trained on data simulated from the wrong descriptors
        learned = next((m for m in c.methods if not m.method.startswith("geometric")), None)
        geometric = next((m for m in c.methods if m.method.startswith("geometric")), None)
        a, b = _mean(learned), _mean(geometric)
        if a is None or b is None:
            continue
        parts.append(f"{c.condition}: {a:.1f} vs geometric {b:.1f} m")
        ok &= a < b
    out.append(Check(name="learned beats the geometric baseline under 0.5 deg descriptor errors",
                     passed=ok if parts else None, detail="; ".join(parts)))
    return tuple(out)


def _table_ii_check(name: str, checks: tuple[PaperCheck, ...]) -> Check:
    """Pass when every bin is at or below the paper; a bin above it says whether the paper's figure is beyond the
    per-frame bound of this geometry and noise model (the escape the issue allows: the report must show it)."""
    measured = [c for c in checks if c.ours_at_or_below_paper is not None]
    return Check(
        name=name,
        passed=all(c.ours_at_or_below_paper for c in measured) if measured else None,
        detail="; ".join(f"{c.bin_nm:g} NM: {c.ours_euclidean_mean_m:.1f} vs {c.paper_euclidean_mean_m:g} m"
                         + ("" if c.ours_at_or_below_paper else _beyond_bound(c)) for c in measured),
    )


def _beyond_bound(check: PaperCheck) -> str:
    if check.paper_below_bound:
        return " (paper's RMS below the per-frame no-prior bound here)"
    if check.paper_below_bound is False:
        return " (reachable per frame: the bound is below the paper)"
    return ""


def read_report(path: Path | str) -> EvaluationReport:
    """Load a metrics.json written by `EvaluationReport.to_json`."""
    return EvaluationReport.model_validate_json(Path(path).read_text(encoding="utf-8"))
