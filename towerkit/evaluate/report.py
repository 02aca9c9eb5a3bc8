"""report.md: the tables of an EvaluationReport in Markdown (pure: report in, text out).

Table II follows the paper (lat/lon errors signed, along/cross as absolute values, Euclidean = horizontal geodesic
distance; mean +- std per bin of true distance to touchdown) with the paper's numbers beside ours, then every
method, the Cramer-Rao bound, the robustness conditions and the breakdowns.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from towerkit.evaluate.bound import BoundBin
from towerkit.evaluate.box_scale import box_scale_section
from towerkit.evaluate.accuracy import GroupMetrics, MethodMetrics
from towerkit.evaluate.paper import PAPER_TABLE_II
from towerkit.evaluate.fleet import fleet_section
from towerkit.evaluate.result import EvaluationReport, PaperCheck
from towerkit.evaluate.stats import Summary, bin_title
from towerkit.evaluate.video import video_section

DEFINITIONS = (
    "Errors are prediction minus truth. Latitude/longitude errors are signed, in 1e-5 degrees. Along-track and "
    "cross-track errors are resolved in the runway frame (pyproj azimuthal equidistant frame at the threshold, "
    "rotated to the landing course); Table II shows their absolute values (|along|, |cross|) as the paper does, the "
    "signed means are under 'Biases'. Euclidean error = horizontal geodesic distance (pyproj Geod.inv). Rows are bins "
    "of TRUE distance to touchdown: '2 NM' = (0, 2] NM. std is the sample standard deviation; p95 the 95th percentile.",
    "Cramer-Rao bound: per frame, F = sum over detecting cameras of J^T Sigma^-1 J, J = d(x, y, w, h)/d(along, cross, "
    "up) by central differences through the projected aircraft shape, Sigma from the detector noise model (centre "
    "sigma, size sigma 0.5 px + 3 %). Bin values are RMS over frames (sqrt of the mean variance): any unbiased "
    "per-frame estimator has at least this RMS error. 'E|e|' is the mean Euclidean error an efficient estimator would "
    "make. A method with a trajectory prior (aircraft fly the published vertical profile) or temporal filtering is "
    "biased per frame and can beat this 3-D bound. 'on profile' is the bound for an estimator that knows the "
    "aircraft flies the nominal vertical profile exactly (up = profile(along): unknowns along and cross); in the "
    "level segment that is knowing the height, on the glide path it helps little (the elevation angle seen from "
    "near touchdown barely changes with range). 'on path' also fixes cross = 0 (the localizer centreline), leaving "
    "along as the only unknown: for cameras beside the runway a bearing that must meet the centreline fixes the "
    "range, so this prior is strong. Simulated aircraft stay within a few metres of that path inside ~7 NM, so a "
    "model trained on such approaches can learn and exploit it.",
    "Verdicts compare the paper's RMS (sqrt(mean^2 + std^2)) with the bounds' RMS for frames that every camera "
    "detected (the best case of this geometry and noise model): the weakest prior under which the figure is "
    "reachable, or 'impossible' when it is below even the on-path bound.",
)


def _f(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _table(headers: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _mps(summary: Summary | None, digits: int = 1) -> str:
    return "-" if summary is None else summary.mean_pm_std(digits)


def _pair(values: tuple[float, float]) -> str:
    return f"{values[0]:g} ± {values[1]:g}"


def table_ii(metrics: MethodMetrics) -> str:
    rows = []
    for g in metrics.by_distance:
        rows.append([
            bin_title(g.label), str(g.n), _mps(g.lat_1e5deg), _mps(g.lon_1e5deg), _mps(g.along_abs_m),
            _mps(g.cross_abs_m), _mps(g.euclidean_m), _f(g.euclidean_m.median), _f(g.euclidean_m.p95),
        ])
    return _table(
        ["to touchdown", "n", "lat err 1e-5 deg", "lon err 1e-5 deg", "along m", "cross m", "Euclidean m", "median m", "p95 m"],
        rows,
    )


def paper_table_ii() -> str:
    rows = [[bin_title(r.bin_nm), _pair(r.lat_1e5deg), _pair(r.lon_1e5deg), _pair(r.along_m), _pair(r.cross_m),
             _pair(r.euclidean_m)] for r in PAPER_TABLE_II]
    return _table(["to touchdown", "lat err 1e-5 deg", "lon err 1e-5 deg", "along m", "cross m", "Euclidean m"], rows)


TRACKED_NOTE = (
    "The same model's per-frame positions through a causal Kalman filter (towerkit.track), run over each test "
    "approach in time order: each frame's position uses that frame and earlier ones only, outliers are gated out and "
    "missed frames coasted. The paper's Table II is per frame (the table above); this is what a tower system that "
    "tracks reports, scored on the same frames."
)


def comparison_table(report: EvaluationReport) -> str:
    tracked = {c.bin_nm: c for c in report.tracked_paper_checks}
    rows = []
    for c in report.paper_checks:
        verdict = paper_verdict(c)
        ours = "-" if c.ours_euclidean_mean_m is None else f"{_f(c.ours_euclidean_mean_m)} (RMS {_f(c.ours_euclidean_rms_m)})"
        rows.append([
            bin_title(c.bin_nm), f"{c.paper_euclidean_mean_m:g} ± {c.paper_euclidean_std_m:g} (RMS {c.paper_euclidean_rms_m:.1f})",
            ours, {True: "yes", False: "no", None: "-"}[c.ours_at_or_below_paper],
        ])
        if tracked:
            t = tracked.get(c.bin_nm)
            rows[-1] += ["-" if t is None or t.ours_euclidean_mean_m is None else
                         f"{_f(t.ours_euclidean_mean_m)} ({'yes' if t.ours_at_or_below_paper else 'no'})"]
        rows[-1] += [_f(c.bound_horizontal_rms_m), _f(c.bound_profile_rms_m), _f(c.bound_path_rms_m), verdict]
    headers = ["to touchdown", "paper Euclidean m", f"ours ({report.reference_method}) m", "ours <= paper"]
    if tracked:
        headers.append(f"{report.tracked_method} m (<= paper)")
    headers += ["bound RMS: no prior m", "on the profile m", "on the path m", "paper figure"]
    return _table(headers, rows)


def paper_verdict(check: PaperCheck) -> str:
    """What the bounds say about one paper figure, from the weakest prior that makes it reachable."""
    if check.paper_below_bound is None:
        return "-"
    if check.paper_below_path_bound:
        return "**impossible** (even on the known path)"
    if check.paper_below_profile_bound:
        return "needs the lateral path (localizer) as prior"
    if check.paper_below_bound:
        return "needs a trajectory prior (vertical profile)"
    return "possible without priors"


def methods_table(methods: Sequence[MethodMetrics], reference: str | None = None) -> str:
    headers = ["method", "n"] + [bin_title(g.label) for g in (methods[0].by_distance if methods else ())]
    headers += ["all: mean", "median", "p95", "MAPE lat/lon %"]
    rows = []
    for m in methods:
        name = f"**{m.method}**" if m.method == reference else m.method
        mape = f"{_f(m.mape_lat_pct, 4)} / {_f(m.mape_lon_pct, 5)}"
        rows.append([name, f"{m.n_predicted}/{m.n_frames}"] + [_mps(g.euclidean_m) for g in m.by_distance]
                    + [_f(m.overall.euclidean_m.mean), _f(m.overall.euclidean_m.median), _f(m.overall.euclidean_m.p95), mape])
    return _table(headers, rows)


def along_table(methods: Sequence[MethodMetrics]) -> str:
    headers = ["method"] + [bin_title(g.label) for g in (methods[0].by_distance if methods else ())]
    rows = [[m.method] + [f"{_mps(g.along_abs_m)} / {_mps(g.cross_abs_m)}" for g in m.by_distance] for m in methods]
    return _table(headers, rows)


def bound_table(bins: Sequence[BoundBin]) -> str:
    rows = [[
        bin_title(b.label), str(b.n), _f(b.along_rms_m), _f(b.cross_rms_m, 2), _f(b.up_rms_m, 2), _f(b.horizontal_rms_m),
        _f(b.horizontal_median_m), _f(b.expected_euclidean_m), _f(b.horizontal_rms_profile_m),
        _f(b.expected_euclidean_profile_m), _f(b.horizontal_rms_path_m), _f(b.expected_euclidean_path_m),
    ] for b in bins]
    return _table(
        ["to touchdown", "frames", "along RMS m", "cross RMS m", "up RMS m", "horizontal RMS m", "horizontal median m",
         "E|e| m", "on profile: RMS m", "on profile: E|e| m", "on path: RMS m", "on path: E|e| m"],
        rows,
    )


def posterior_bound_section(report: EvaluationReport) -> list[str]:
    """The tracked row beside the bound over time (per motion model) and the per-frame bound, mean error per bin."""
    if not report.posterior_bound:
        return []
    tracked = report.method(report.tracked_method) if report.tracked_method else None
    ref = report.method(report.reference_method) if report.reference_method else None
    labels = [b.label for b in next(iter(report.posterior_bound.values()))]
    rows = []
    if tracked is not None:
        rows.append([tracked.method] + [_f(g.euclidean_m.mean) for g in tracked.by_distance])
    if ref is not None:
        rows.append([f"{ref.method} (per frame)"] + [_f(g.euclidean_m.mean) for g in ref.by_distance])
    for name, bins in report.posterior_bound.items():
        q = report.posterior_bound_psd.get(name)
        psd = "" if q is None else " (q " + " / ".join(f"{v:.3g}" for v in q) + " m^2/s^3)"
        rows.append([f"posterior bound, {name} motion{psd}"] + [_f(b.expected_euclidean_m) for b in bins])
    if report.bound:
        rows.append(["per-frame bound (no prior)"] + [_f(b.expected_euclidean_m) for b in report.bound])
    return ["## Bound over time (posterior Cramér-Rao bound)", "", POSTERIOR_NOTE, "",
            _table(["mean Euclidean m"] + [bin_title(label) for label in labels], rows), ""]


POSTERIOR_NOTE = (
    "Mean horizontal error an efficient estimator would make (E|e|), per bin, beside the methods' mean Euclidean "
    "error. The posterior bound adds up every earlier frame of the approach under a constant-velocity motion model "
    "with white acceleration q (along / cross / up); 'trajectories' measures q from the test approaches' own "
    "velocity changes over 1 s (the limit for an estimator that knew how smoothly they fly), 'track filter' is the "
    "filter's own q (it follows the per-frame estimator's drifting bias, so it assumes far more manoeuvring).")


def _group_rows(groups: Sequence[GroupMetrics]) -> list[list[str]]:
    return [[g.label, str(g.n), _mps(g.euclidean_m), _f(g.euclidean_m.median), _f(g.euclidean_m.p95),
             _mps(g.along_abs_m), _mps(g.cross_abs_m)] for g in groups]


def breakdown_table(groups: Sequence[GroupMetrics], first: str) -> str:
    return _table([first, "n", "Euclidean m", "median m", "p95 m", "along m", "cross m"], _group_rows(groups))


def bias_table(metrics: MethodMetrics) -> str:
    rows = [[bin_title(g.label), _mps(g.along_m), _mps(g.cross_m), _mps(g.up_abs_m)] for g in metrics.by_distance]
    return _table(["to touchdown", "along (signed) m", "cross (signed) m", "|height| m"], rows)


def checks_section(report: EvaluationReport) -> list[str]:
    if not report.checks:
        return []
    mark = {True: "pass", False: "**fail**", None: "not measured"}
    rows = [[c.name, mark[c.passed], c.detail or "-"] for c in report.checks]
    return ["## Checks", "", _table(["check", "result", "measured (mean Euclidean error)"], rows), ""]


def robustness_section(report: EvaluationReport) -> list[str]:
    if not report.robustness:
        return []
    lines = ["## Robustness", "",
             "Euclidean error (m, mean ± std) per bin under each condition; the learned model is the reference "
             f"model ({report.reference_method}).", ""]
    first = report.robustness[0].methods[0] if report.robustness[0].methods else None
    bins = [bin_title(g.label) for g in (first.by_distance if first else ())]
    rows = []
    for c in report.robustness:
        for m in c.methods:
            rows.append([c.condition, m.method, f"{m.n_predicted}/{m.n_frames}"] + [_mps(g.euclidean_m) for g in m.by_distance]
                        + [_f(m.overall.euclidean_m.mean), _f(m.overall.euclidean_m.median)])
    lines.append(_table(["condition", "method", "n"] + bins + ["all: mean", "median"], rows))
    lines.append("")
    lines += [f"- {c.condition}: {c.note}" for c in report.robustness if c.note]
    lines.append("")
    return lines


OOD_NOTE = (
    "The test scenarios re-flown off the simulator's nominal approach (towerkit.workflows.ood): same scenario seeds, "
    "so the same detector-noise streams and times of day; only the flown path differs. Cells: mean Euclidean error "
    "(m) of {reference} / of the {geometric} baseline under the condition, and ({reference} under the condition) / "
    "({reference} nominal); 'bound x' is the per-frame Cramer-Rao bound's mean error under the condition over its "
    "nominal value (where it grows, the geometry itself is worse and no estimator keeps its nominal error). Checks per "
    "condition: every bin within {limit:g}x nominal, and at or below the geometric baseline."
)


def ood_section(report: EvaluationReport) -> list[str]:
    ood = report.ood
    if ood is None:
        return []
    mark = {True: "yes", False: "**no**", None: "-"}
    labels = [g.label for g in ood.nominal[0].by_distance] if ood.nominal else []
    reference, geometric = ood.nominal_method(ood.reference_method), ood.nominal_method(ood.geometric_method)
    head = ["condition"] + [bin_title(label) for label in labels] + [f"<= {ood.ratio_limit:g}x nominal", "<= geometric"]
    rows = [["nominal"] + [f"{_f(a.mean)} / {_f(b.mean)}" for a, b in zip(reference.by_distance, geometric.by_distance)]
            + ["", ""]] if reference is not None and geometric is not None else []
    for c in ood.conditions:
        if c.status != "scored":
            continue
        cells = [f"{_f(b.learned_m)} / {_f(b.geometric_m)} (x{_f(b.ratio_to_nominal, 2)}"
                 + (f"; bound x{_f(b.bound_ratio_to_nominal, 2)})" if b.bound_ratio_to_nominal is not None else ")")
                 for b in c.bins]
        rows.append([c.condition] + cells + [mark[c.within_1_5x_nominal], mark[c.at_or_below_geometric]])
    lines = ["## Out of distribution", "",
             OOD_NOTE.format(reference=ood.reference_method, geometric=ood.geometric_method, limit=ood.ratio_limit), ""]
    lines += [_table(head, rows), ""]
    every = [("nominal", m) for m in ood.nominal] + [(c.condition, m) for c in ood.conditions for m in c.methods]
    if every:
        lines += ["Every method, mean Euclidean error (m) with its 95 % approach-bootstrap interval:", "",
                  _table(["condition", "method"] + [bin_title(label) for label in labels] + ["all"],
                         [[name, m.method] + [g.text() for g in m.by_distance] + [m.overall.text()] for name, m in every]),
                  ""]
    for c in ood.conditions:
        overrides = ", ".join(f"{k}={v}" for k, v in c.overrides.items())
        lines.append(f"- {c.condition}: " + (f"{c.note} ({overrides})" if c.note else overrides)
                     + (f"; {c.reason}" if c.reason else f"; {c.data_dir}"))
    return lines + [""]


INTERVALS_NOTE = (
    "Mean Euclidean error (m) with its 95 % bootstrap interval over test approaches: each resample draws the test "
    "approaches with replacement and keeps all of each one's frames (frames of one approach are not independent). "
    "'minus reference' is the paired difference (same resamples) to the reference method: an interval that "
    "excludes 0 is a difference these approaches support. With few approaches the intervals are coarse."
)


def intervals_section(report: EvaluationReport) -> list[str]:
    if not report.intervals:
        return []
    first = report.intervals[0]
    headers = ["method", "condition"] + [bin_title(g.label) for g in first.by_distance] + ["all", "approaches"]
    rows = []
    for item in report.intervals:
        rows.append([item.method, item.condition or "nominal"] + [g.text() for g in item.by_distance]
                    + [item.overall.text(), str(item.overall.n_approaches)])
        if item.versus is not None and item.difference_overall is not None:
            rows.append([f"{item.method} minus {item.versus}", item.condition or "nominal"]
                        + [g.text() for g in item.difference_by_distance] + [item.difference_overall.text(), ""])
    return ["## Intervals (approach bootstrap)", "", INTERVALS_NOTE, "", _table(headers, rows), ""]


def protocol_lines(report: EvaluationReport) -> list[str]:
    lines = []
    if report.protocol.get("note"):
        lines.append(f"Protocol: {report.protocol['note']}.")
    if report.tracker_sigma_source:
        lines.append(f"Track filter sigma table: {report.tracker_sigma_source} (validation or the default; never the "
                     "test split).")
    for name, run in report.runs.items():
        if run.get("frame_sets_drawn") is not None:
            epochs = ", ".join(f"{k} {v}" for k, v in run.get("epochs_run", {}).items())
            lines.append(f"Training budget of '{name}': {run['frame_sets_drawn']:,} frame-sets drawn ({epochs} epochs x "
                         f"{run.get('samples_per_epoch'):,}), {run.get('training_minutes')} min.")
    return lines + ([""] if lines else [])


def render_markdown(report: EvaluationReport, figures: Sequence[tuple[str, str]] = ()) -> str:
    """The whole report.md; `figures` are (file name, caption) pairs next to it."""
    ref = report.method(report.reference_method) if report.reference_method else None
    lines = [f"# {report.title}", ""]
    d = report.dataset
    if d:
        lines.append("Dataset: " + ", ".join(f"{k} {v}" for k, v in d.items()) + ".")
    if report.model:
        lines.append("Model: " + ", ".join(f"{k} {v}" for k, v in report.model.items()) + ".")
    lines += ["Detector noise model: " + ", ".join(f"{k} {v}" for k, v in report.noise.items()) + ".", ""]
    lines += protocol_lines(report)
    lines += checks_section(report)
    if ref is not None:
        lines += [f"## Table II: {ref.method}, test scenarios", "", table_ii(ref), "",
                  "Paper (Ali, Pham, Alam, Table II):", "", paper_table_ii(), ""]
        lines += [f"MAPE: latitude {_f(ref.mape_lat_pct, 4)} %, longitude {_f(ref.mape_lon_pct, 5)} % "
                  f"(paper: about {report.paper_mape_pct:g} % for both).", ""]
    tracked = report.method(report.tracked_method) if report.tracked_method else None
    if tracked is not None:
        lines += [f"## Table II: {tracked.method}, test scenarios (tracked; not the paper's per-frame method)", "",
                  TRACKED_NOTE, "", table_ii(tracked), "", f"Filter: {tracked.description}.", ""]
    if report.paper_checks:
        lines += ["## Ours, the paper and the physical limit", "", comparison_table(report), ""]
    if report.nominal:
        lines += ["## Methods on the same test frames", "",
                  "Euclidean error (m, mean ± std) per bin; n = frames predicted / frames with a detection.", "",
                  methods_table(report.nominal, report.reference_method), "",
                  "Along-track / cross-track error (|.|, m, mean ± std):", "", along_table(report.nominal), ""]
    if report.bound:
        lines += ["## Cramér-Rao bound (one frame, this geometry and noise model)", "", "All test frames:", "",
                  bound_table(report.bound), ""]
        for label, bins in report.bound_by_camera_count.items():
            lines += [f"Frames detected by {label}:", "", bound_table(bins), ""]
    lines += posterior_bound_section(report)
    lines += robustness_section(report)
    lines += intervals_section(report)
    lines += ood_section(report)
    lines += fleet_section(report)
    lines += box_scale_section(report.box_scale)
    lines += video_section(report.video)
    if ref is not None:
        lines += [f"## Breakdowns ({ref.method})", "", "By time of day:", "", breakdown_table(ref.by_time_of_day, "time"), "",
                  "By number of cameras that detected the aircraft:", "",
                  breakdown_table(ref.by_camera_count, "cameras"), "", "Biases:", "", bias_table(ref), ""]
    if figures:
        lines += ["## Figures", ""]
        for name, caption in figures:
            lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    lines += ["## Definitions", ""] + [f"- {text}" for text in DEFINITIONS] + [""]
    lines += [f"- {note}" for note in report.notes]
    if report.timings_s:
        lines += ["", "Timings (s): " + ", ".join(f"{k} {v:.1f}" for k, v in report.timings_s.items()) + "."]
    lines.append("")
    return "\n".join(lines)

