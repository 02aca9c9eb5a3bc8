"""Write a report directory: metrics.json, report.md, the PNG figures and the reference method's per-frame
predictions (predictions.csv), each file atomically."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from towerkit.evaluate.plots import (
    FIGURE_CAPTIONS,
    plot_error_vs_distance,
    plot_latlon_errors,
    plot_methods,
    plot_ood,
    plot_training_curves,
    plot_trajectories,
    plot_video,
)
from towerkit.evaluate.report import render_markdown
from towerkit.evaluate.suite import SuiteOutput
from towerkit.evaluate.tracking import TRACKED
from towerkit.files import write_csv_atomic, write_text_atomic


def predictions_table(output: SuiteOutput, method: str) -> pd.DataFrame:
    """Per-frame predictions and errors of one method (truth columns for reference)."""
    result, s = output.nominal[method], output.samples
    e = result.errors
    table = pd.DataFrame({
        "scenario_id": s.scenario_id, "frame": s.frame, "n_cameras": s.n_cameras, "dtt_nm": s.dtt_nm,
        "true_lat_deg": s.lat_deg, "true_lon_deg": s.lon_deg, "pred_lat_deg": result.pred_lat_deg,
        "pred_lon_deg": result.pred_lon_deg, "lat_err_1e5deg": e.lat_1e5deg, "lon_err_1e5deg": e.lon_1e5deg,
        "along_err_m": e.along_m, "cross_err_m": e.cross_m, "euclidean_m": e.euclidean_m,
    })
    if output.frame_bound is not None:
        table["bound_horizontal_sigma_m"] = output.frame_bound.horizontal_sigma_m
    tracked = output.nominal.get(TRACKED)
    if tracked is not None and method != TRACKED:  # the filtered positions beside the per-frame ones
        table["track_lat_deg"], table["track_lon_deg"] = tracked.pred_lat_deg, tracked.pred_lon_deg
        table["track_euclidean_m"] = tracked.errors.euclidean_m
        if "track_status" in output.extra:
            table["track_status"] = output.extra["track_status"]
    return table


def write_report_dir(
    out_dir: Path | str, output: SuiteOutput, history: Any = None
) -> list[Path]:
    """Write every file of the report directory; returns the paths written (figures that had no data are skipped)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = output.report
    written: list[Path] = []
    reference = report.reference_method if report.reference_method in output.nominal else next(iter(output.nominal), None)
    bound = report.bound_by_camera_count.get(f"{len(output.samples.camera_ids)} cameras", report.bound)
    figures: list[tuple[str, str]] = []

    def add(path: Path | None) -> None:
        if path is not None:
            written.append(path)
            figures.append((path.name, FIGURE_CAPTIONS[path.name]))

    add(plot_training_curves(out / "training_curves.png", history))
    if reference is not None:
        result = output.nominal[reference]
        add(plot_trajectories(out / "trajectories.png", result, output.samples))
        add(plot_error_vs_distance(out / "error_vs_distance.png", result, output.samples, bound))
        add(plot_latlon_errors(out / "latlon_error.png", result, output.samples))
        table = predictions_table(output, reference)
        path = out / "predictions.csv"
        write_csv_atomic(path, table, float_format="%.9g")
        written.append(path)
    if output.nominal:
        add(plot_methods(out / "methods.png", output.nominal, output.samples, bound))
    if report.ood is not None:
        add(plot_ood(out / "ood.png", report.ood))
    if report.video is not None:
        add(plot_video(out / "video.png", report.video))
    write_text_atomic(out / "metrics.json", report.to_json())
    write_text_atomic(out / "report.md", render_markdown(report, figures))
    return [out / "metrics.json", out / "report.md", *written]

