"""`towerkit camera box-scale`: fit a run's per-camera box-scale correction on a short recording with truth, through
the frozen model (no training), and write the corrected run (towerkit.workflows.box_scale)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

console = Console()


def camera_box_scale(
    model: Path = typer.Argument(..., help="Trained run directory"),
    out: Path = typer.Option(..., "--out", help="New run directory to write (the model with the correction)"),
    recorded: Path = typer.Option(None, "--recorded", help="Recording directory (docs/DATASET.md, Recorded data): "
                                  "a few minutes of this detector's boxes with surveillance truth"),
    data: Path = typer.Option(None, "--data", help="Or a dataset directory, with --scenario"),
    scenario: list[str] = typer.Option([], "--scenario", help="With --data: a non-test scenario id to fit on (repeat)"),
    no_height: bool = typer.Option(False, "--no-height", help="Fit the width factors only"),
) -> None:
    """Fit each camera's box width and height factors that minimise the position error on the recording; the
    corrected run applies them to every box before the estimator (`bundle build` carries them to `towerkit run`)."""
    from towerkit.evaluate.box_scale_fit import BoxScaleFitConfig
    from towerkit.workflows.box_scale import fit_run_box_scale

    err = Console(stderr=True)

    def warn(message: str) -> None:
        err.print(f"[yellow]warning:[/yellow] {escape(message)}", soft_wrap=True)

    fit, where = fit_run_box_scale(model, out, recorded, data, tuple(scenario), BoxScaleFitConfig(height=not no_height),
                                   warn)
    for camera, (w, h) in fit.factors.items():
        console.print(f"{camera}: width x{w:.4f}, height x{h:.4f}", soft_wrap=True)
    console.print(f"mean horizontal error on {escape(where)}: {fit.before_m:.1f} m -> {fit.after_m:.1f} m "
                  f"({fit.n_frames} frame-sets, {fit.evaluations} passes of the frozen model)", soft_wrap=True)
    console.print(f"wrote {out}")
