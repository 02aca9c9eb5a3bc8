"""PNG figures of a report (matplotlib, Agg backend, imported on first use), numbered after the paper's.

- Fig. 7 `training_curves.png`: latitude/longitude MAPE and validation error per epoch (RUN_DIR/history.csv);
- Fig. 8 `trajectories.png`: predicted versus true tracks of the test scenarios in the runway frame;
- Fig. 9 `error_vs_distance.png`: along-track, cross-track and Euclidean error per distance bin (box plots), with
  the paper's mean and the Cramer-Rao bound;
- Fig. 10 `latlon_error.png`: latitude and longitude errors per bin (box plots);
- `methods.png`: mean Euclidean error per bin of every method, the paper and the mean error an efficient estimator
  would make at the bound (log scale);
- `ood.png`: mean Euclidean error per bin under each out-of-distribution condition, the reference model against the
  geometric baseline, with the reference's nominal errors (log scale);
- `video.png`: the video Table II (towerkit.evaluate.video): mean and p95 Euclidean error per bin of the detector
  and the oracle on the rendered frames, per frame and tracked, with the box-level rows; the detector's width and
  height error per bin (median, and the std as bars).
Boxes span the quartiles, whiskers the 5th to 95th percentiles; outliers are not drawn.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from towerkit.evaluate.bound import BoundBin
from towerkit.evaluate.accuracy import MethodResult
from towerkit.evaluate.paper import PAPER_TABLE_II, paper_row
from towerkit.evaluate.samples import EvalSet
from towerkit.evaluate.stats import BIN_EDGES_NM, bin_title, distance_bin_index
from towerkit.files import write_bytes_atomic

DPI = 110


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI)
    _pyplot().close(fig)
    write_bytes_atomic(path, buffer.getvalue())
    return path


def _per_bin(values: np.ndarray, dtt_nm: np.ndarray) -> list[np.ndarray]:
    bins = distance_bin_index(dtt_nm)
    finite = np.isfinite(values)
    return [values[(bins == i) & finite] for i in range(len(BIN_EDGES_NM) - 1)]


def _boxplot(ax: Any, groups: list[np.ndarray], positions: Sequence[float], color: str, width: float = 0.6) -> None:
    data = [g if g.size else np.array([np.nan]) for g in groups]
    ax.boxplot(
        data, positions=list(positions), widths=width, whis=(5, 95), showfliers=False, patch_artist=True,
        boxprops={"facecolor": color, "alpha": 0.55}, medianprops={"color": "black"},
    )


def plot_error_vs_distance(
    path: Path, result: MethodResult, samples: EvalSet, bound: Sequence[BoundBin] = (), title: str = ""
) -> Path:
    """Fig. 9: |along|, |cross| and Euclidean error per bin with the paper's means and the bound's RMS."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), layout="constrained")
    x = np.arange(1, len(BIN_EDGES_NM))
    paper = {"along": [r.along_m[0] for r in PAPER_TABLE_II], "cross": [r.cross_m[0] for r in PAPER_TABLE_II],
             "euclidean": [r.euclidean_m[0] for r in PAPER_TABLE_II]}
    bound_rms = {"along": [b.along_rms_m for b in bound], "cross": [b.cross_rms_m for b in bound],
                 "euclidean": [b.horizontal_rms_m for b in bound]}
    errors = {"along": np.abs(result.errors.along_m), "cross": np.abs(result.errors.cross_m),
              "euclidean": result.errors.euclidean_m}
    names = {"along": "(a) along-track |error| (m)", "cross": "(b) cross-track |error| (m)",
             "euclidean": "(c) Euclidean error (m)"}
    for ax, key in zip(axes, ("along", "cross", "euclidean")):
        # log axis: errors are |.|; exact zeros (rare) are lifted to 1 mm so they stay on the plot
        _boxplot(ax, _per_bin(np.maximum(errors[key], 1e-3), samples.dtt_nm), x, "tab:blue")
        ax.plot(x, paper[key], "r^", label="paper mean")
        if bound:
            ax.plot(x, [np.nan if v is None else v for v in bound_rms[key]], "k--", marker="o", ms=3,
                    label="bound RMS (every camera detects)")
        ax.set_xticks(x, [bin_title(e) for e in BIN_EDGES_NM[1:]])
        ax.set_xlabel("distance to touchdown bin")
        ax.set_title(names[key], fontsize=10)
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.suptitle(title or f"{result.method}: error versus distance to touchdown", fontsize=11)
    return _save(fig, path)


def plot_latlon_errors(path: Path, result: MethodResult, samples: EvalSet) -> Path:
    """Fig. 10: latitude and longitude errors (1e-5 deg, signed) per bin, paper means marked."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    x = np.arange(1, len(BIN_EDGES_NM))
    for ax, values, paper, name in (
        (axes[0], result.errors.lat_1e5deg, [r.lat_1e5deg[0] for r in PAPER_TABLE_II], "latitude error (1e-5 deg)"),
        (axes[1], result.errors.lon_1e5deg, [r.lon_1e5deg[0] for r in PAPER_TABLE_II], "longitude error (1e-5 deg)"),
    ):
        _boxplot(ax, _per_bin(values, samples.dtt_nm), x, "tab:green")
        ax.plot(x, paper, "r^", label="paper mean")
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_xticks(x, [bin_title(e) for e in BIN_EDGES_NM[1:]])
        ax.set_xlabel("distance to touchdown bin")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{result.method}: latitude and longitude errors", fontsize=11)
    return _save(fig, path)


def plot_trajectories(path: Path, result: MethodResult, samples: EvalSet) -> Path:
    """Fig. 8: true tracks (lines) and predictions (dots) of each test scenario, plan view in the runway frame,
    and the along-track error over the approach."""
    plt = _pyplot()
    fig, (plan, err) = plt.subplots(2, 1, figsize=(12, 7.5), gridspec_kw={"height_ratios": [1.3, 1]}, layout="constrained")
    along, cross = result.pred_runway_m[:, 0], result.pred_runway_m[:, 1]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, scenario in enumerate(sorted(set(samples.scenario_id.tolist()))):
        rows = np.flatnonzero(samples.scenario_id == scenario)
        rows = rows[np.argsort(samples.frame[rows])]
        colour = colours[k % len(colours)]
        label = f"{scenario} ({samples.time_of_day[rows[0]]})"
        plan.plot(samples.runway_m[rows, 0] / 1000.0, samples.runway_m[rows, 1], color=colour, lw=1.2, label=f"{label} truth")
        step = max(1, len(rows) // 400)
        plan.plot(along[rows][::step] / 1000.0, cross[rows][::step], ".", color=colour, ms=2.5, alpha=0.7)
        err.plot(samples.dtt_nm[rows][::step], (along - samples.runway_m[:, 0])[rows][::step], ".", color=colour, ms=2,
                 alpha=0.7, label=label)
    plan.set_xlabel("along-track (km from threshold; approach is negative)")
    plan.set_ylabel("cross-track (m, right of course)")
    plan.set_title("predicted (dots) versus true (lines) tracks, runway frame", fontsize=10)
    plan.grid(alpha=0.3)
    plan.legend(fontsize=7, ncol=3)
    err.set_xlabel("distance to touchdown (NM)")
    err.set_ylabel("along-track error (m)")
    err.invert_xaxis()
    err.set_yscale("symlog", linthresh=10.0)
    err.grid(alpha=0.3)
    fig.suptitle(f"{result.method}: test scenarios", fontsize=11)
    return _save(fig, path)


def plot_methods(
    path: Path, results: Mapping[str, MethodResult], samples: EvalSet, bound: Sequence[BoundBin] = ()
) -> Path:
    """Mean Euclidean error per bin of every method, the paper's Table II and the bound (log scale)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10.5, 4.5), layout="constrained")
    x = np.array(BIN_EDGES_NM[1:])
    for name, result in results.items():
        means = [g.euclidean_m.mean for g in result.metrics.by_distance]
        ax.plot(x, [np.nan if m is None else m for m in means], marker="o", label=name)
    ax.plot(x, [r.euclidean_m[0] for r in PAPER_TABLE_II], "r^--", label="paper (Table II)")
    if bound:  # an efficient estimator's mean error, comparable with the means plotted
        ax.plot(x, [np.nan if b.expected_euclidean_m is None else b.expected_euclidean_m for b in bound], "k--",
                label="bound: efficient mean error")
        ax.plot(x, [np.nan if b.expected_euclidean_profile_m is None else b.expected_euclidean_profile_m for b in bound],
                "k:", label="bound: efficient mean error on the vertical profile")
        ax.plot(x, [np.nan if b.expected_euclidean_path_m is None else b.expected_euclidean_path_m for b in bound],
                "k-.", label="bound: efficient mean error on the nominal path")
    ax.set_yscale("log")
    ax.set_xticks(x, [bin_title(e) for e in x])
    ax.set_xlabel("distance to touchdown bin")
    ax.set_ylabel("mean Euclidean error (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("methods on the same test frames", fontsize=10)
    return _save(fig, path)


def plot_training_curves(path: Path, history: Any) -> Path | None:
    """Fig. 7 from history.csv (pandas DataFrame): MAPE of latitude and longitude and validation error per epoch,
    phases laid end to end. None when the history has no MAPE columns."""
    if history is None or "val_mape_lat_pct" not in getattr(history, "columns", ()):
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), layout="constrained")
    offset = 0
    for phase in list(dict.fromkeys(history["phase"].tolist())):
        part = history[history["phase"] == phase]
        for head in sorted(set(part["head"].astype(str))):
            rows = part[part["head"].astype(str) == head].sort_values("epoch")
            epochs = rows["epoch"].to_numpy() + offset
            label = f"{phase}: {head}"
            axes[0].plot(epochs, rows["val_mape_lat_pct"], marker=".", label=label)
            axes[1].plot(epochs, rows["val_mape_lon_pct"], marker=".", label=label)
            axes[2].plot(epochs, rows["val_mean_error_m"], marker=".", label=label)
        offset += int(part["epoch"].max()) + 1
    for ax, name in zip(axes, ("latitude MAPE (%)", "longitude MAPE (%)", "validation mean error (m)")):
        ax.set_yscale("log")
        ax.set_xlabel("epoch (phases in sequence)")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3, which="both")
    axes[2].legend(fontsize=7)
    fig.suptitle("training curves (validation scenarios)", fontsize=11)
    return _save(fig, path)


def plot_ood(path: Path, ood: Any) -> Path | None:
    """One panel per scored OOD condition (towerkit.evaluate.ood.OodReport): the reference model and the geometric
    baseline per bin under it (95 % approach-bootstrap intervals as bars) and the reference's nominal errors. None
    when no condition was scored."""
    scored = [c for c in ood.conditions if c.status == "scored"]
    if not scored:
        return None
    plt = _pyplot()
    cols = min(4, len(scored))
    rows = (len(scored) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.8 * rows), layout="constrained", squeeze=False,
                             sharex=True, sharey=True)
    x = np.array(BIN_EDGES_NM[1:])

    def draw(ax: Any, row: Any, style: str, label: str, shift: float) -> None:
        if row is None:
            return
        mean = np.array([np.nan if g.mean is None else g.mean for g in row.by_distance])
        low = np.array([np.nan if g.low is None else g.low for g in row.by_distance])
        high = np.array([np.nan if g.high is None else g.high for g in row.by_distance])
        ax.errorbar(x + shift, mean, yerr=np.vstack([mean - low, high - mean]), fmt=style, ms=4, capsize=2,
                    label=label)

    nominal = ood.nominal_method(ood.reference_method)
    for ax, c in zip(axes.flat, scored):
        draw(ax, nominal, "o:", f"{ood.reference_method}, nominal", -0.15)
        draw(ax, c.method(ood.reference_method), "o-", ood.reference_method, 0.0)
        draw(ax, c.method(ood.geometric_method), "s--", ood.geometric_method, 0.15)
        ax.set_title(c.condition, fontsize=9)
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    for ax in axes.flat[len(scored):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xticks(x, [bin_title(e) for e in x], fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("mean Euclidean error (m)", fontsize=8)
    axes.flat[0].legend(fontsize=6)
    fig.suptitle("out of distribution: test scenarios flown off the nominal approach", fontsize=11)
    return _save(fig, path)


def plot_video(path: Path, video: Any) -> Path | None:
    """The video stage's figure (module docstring) from its report section; None when it was not scored."""
    if video is None or video.status != "scored" or not video.rows:
        return None
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    x = np.array(BIN_EDGES_NM[1:])
    lines = {"per frame": "-", "track filter": "--", "box EKF": ":"}
    colours = {False: "tab:red", True: "tab:blue"}
    for row in video.rows:
        oracle = row.detector == "oracle"
        mean = np.array([np.nan if b.euclidean_m.mean is None else b.euclidean_m.mean for b in row.bins])
        p95 = np.array([np.nan if b.euclidean_m.p95 is None else b.euclidean_m.p95 for b in row.bins])
        left.plot(x, mean, ("s" if oracle else "o") + lines.get(row.method, "-."), color=colours[oracle],
                  label=row.name, ms=4)
        left.plot(x, p95, "_", color=colours[oracle], ms=10, mew=1.5 if not row.tracked else 0.8)
    for name, means in video.box_level.items():
        left.plot(x, [np.nan if m is None else m for m in means], "^:", color="grey", ms=4, label=f"box level: {name}")
    rows = [paper_row(float(e)) for e in x]
    paper = [np.nan if r is None else r.euclidean_m[0] for r in rows]
    left.plot(x, paper, "k*", ms=7, label="paper, Table II")
    left.set_yscale("log")
    left.set_ylabel("Euclidean error (m): mean (points), p95 (bars)", fontsize=8)
    left.set_title("position error on rendered frames", fontsize=10)
    left.legend(fontsize=6)
    for detector, colour, shift in ((video.detector.get("backend", "?"), "tab:red", -0.12), ("oracle", "tab:blue", 0.12)):
        pooled = [video.box_error(detector, label) for label in video.labels]
        for k, (axis, marker) in enumerate((("width", "o"), ("height", "s"))):
            median = np.array([np.nan if b is None or getattr(b, f"{axis}_bias_median_px") is None
                               else getattr(b, f"{axis}_bias_median_px") for b in pooled])
            std = np.array([np.nan if b is None or getattr(b, f"{axis}_std_px") is None
                            else getattr(b, f"{axis}_std_px") for b in pooled])
            right.errorbar(x + shift + 0.06 * k, median, yerr=std, fmt=marker + ("-" if k == 0 else ":"), color=colour,
                           ms=4, capsize=2, label=f"{detector} {axis}")
    right.axhline(0.0, color="k", lw=0.6)
    right.set_ylabel("box error, detected - true (px): median, std bars", fontsize=8)
    right.set_title("chosen boxes against the renderer's truth", fontsize=10)
    right.legend(fontsize=6)
    for ax in (left, right):
        ax.set_xticks(x, [bin_title(e) for e in x], fontsize=8)
        ax.grid(alpha=0.3, which="both")
    return _save(fig, path)


FIGURE_CAPTIONS = {
    "training_curves.png": "Fig. 7: latitude and longitude MAPE and validation error during training",
    "trajectories.png": "Fig. 8: predicted versus true tracks of the test scenarios (runway frame)",
    "error_vs_distance.png": "Fig. 9: along-track, cross-track and Euclidean error per distance bin, paper means "
    "(triangles) and the Cramer-Rao bound (dashed)",
    "latlon_error.png": "Fig. 10: latitude and longitude errors per distance bin",
    "methods.png": "Mean Euclidean error of every method, the paper and the bound",
    "ood.png": "Out of distribution: mean Euclidean error per bin under each condition, the reference model against "
    "the geometric baseline (95 % approach-bootstrap intervals), with its nominal errors",
    "video.png": "Video Table II: the detector and the oracle on rendered frames, per frame and tracked, beside the "
    "box-level rows; the detector's box width and height error per bin",
}

