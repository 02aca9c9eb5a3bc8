"""`towerkit detect-errors fit | compare`: a detector error model fitted on rendered training frames, and runs trained
on it (or not) compared on the video path of their validation scenarios (towerkit.workflows.detector_errors)."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from towerkit.cli.options import root_option

app = typer.Typer(no_args_is_help=True, help="Fit a detector's box errors on rendered frames; compare runs on them.")
console = Console()


def _progress_bar():
    from towerkit.cli.evaluate import _run_with_progress

    return _run_with_progress


@app.command("fit")
def fit(
    data: Path = typer.Option(..., "--data", help="Dataset directory at the cameras' frame rate (`towerkit simulate`)"),
    out: Path = typer.Option(..., "--out", help="The model to write (JSON), for `towerkit simulate --detector-errors`"),
    cache: Path = typer.Option(None, "--cache", help="Stream cache directory (default: next to --out)"),
    seconds: float = typer.Option(2.0, "--seconds", min=0.1, max=60.0, help="Length of each window of frames"),
    threads: int = typer.Option(2, "--threads", min=1, max=64, help="Worker processes over the streams"),
    root: Path = root_option(),
) -> None:
    """Render windows of the dataset's training scenarios (not the validation ones a run holds out), run the
    detector of `towerkit run` on them and fit its errors per time of day and box width."""
    from towerkit.descriptors import Registry
    from towerkit.workflows.detector_errors import FitErrorsConfig, fit_detector_errors

    config = FitErrorsConfig(window_seconds=seconds)
    cache_dir = cache if cache is not None else out.with_name(out.stem + "-streams")
    run = _progress_bar()
    model, info = run(lambda progress: fit_detector_errors(data, out, cache_dir, config, Registry.discover(root),
                                                           threads, True, progress))
    table = Table(title=f"{model.detector.get('backend', '?')} boxes against the renderer's truth (all times)")
    for head in ("true width px", "pairs", "recall", "width error % mean / std", "height error % mean / std"):
        table.add_column(head)
    edges = model.width_edges_px
    for k, cell in enumerate(model.cells["all"]):
        label = f"{edges[k]:g}-{edges[k + 1]:g}"
        if cell is None:
            table.add_row(label, "-", "-", "(default noise model)", "")
            continue
        table.add_row(label, str(cell.n_pairs), f"{cell.recall:.3f}",
                      f"{100 * cell.size_rel_mean[0]:+.1f} / {100 * cell.size_rel_std[0]:.1f}",
                      f"{100 * cell.size_rel_mean[1]:+.1f} / {100 * cell.size_rel_std[1]:.1f}")
    console.print(table)
    console.print(f"wrote {out} ({info['frames']} frames in {info['streams']} streams, {info['seconds']:.0f} s)",
                  soft_wrap=True)


@app.command("compare")
def compare(
    data: Path = typer.Option(..., "--data", help="Dataset directory the runs' validation scenarios come from"),
    model: list[str] = typer.Option(..., "--model", help="NAME=RUN_DIR (repeat): runs holding out the same validation "
                                    "scenarios, e.g. one trained on the noise model, one on --detector-errors"),
    cache: Path = typer.Option(..., "--cache", help="Stream cache directory (rendered once for every run)"),
    out: Path = typer.Option(None, "--out", help="Also write the figures as JSON"),
    threads: int = typer.Option(2, "--threads", min=1, max=64, help="Worker processes over the streams"),
    root: Path = root_option(),
) -> None:
    """Each run on the video path of its validation scenarios: per-frame and tracked mean error per bin."""
    from towerkit.descriptors import Registry
    from towerkit.errors import DataError
    from towerkit.files import write_text_atomic
    from towerkit.workflows.detector_errors import compare_on_validation

    runs = {}
    for item in model:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise DataError(f"--model {item!r}: give NAME=RUN_DIR")
        runs[name] = Path(path)
    run = _progress_bar()
    result = run(lambda progress: compare_on_validation(runs, data, cache, Registry.discover(root), threads, progress))
    first = result[next(iter(runs))]
    table = Table(title=f"video path, validation scenarios {', '.join(result['validation_scenarios'])}: mean m")
    table.add_column("run")
    for label in first["labels"]:
        table.add_column(label)
    for name in runs:
        for kind in ("per_frame_m", "tracked_m", "oracle_per_frame_m"):
            table.add_row(f"{name} {kind.removesuffix('_m').replace('_', ' ')}",
                          *("-" if v is None else f"{v:.1f}" for v in result[name][kind]))
    console.print(table)
    if out is not None:
        write_text_atomic(out, json.dumps(result, indent=1))
        console.print(f"wrote {out}")
