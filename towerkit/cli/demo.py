"""`towerkit demo`: the main job on the embedded default airport (Changi): simulate, train, evaluate, bundle, render
a clip and run the bundle on it (towerkit.workflows.demo), then print a Table II-style summary and where things are."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

console = Console() if sys.stdout.isatty() else Console(width=150)  # logs keep the Table II rows on one line


def demo(
    airport: str = typer.Option("WSSS", help="Airport ICAO of the embedded descriptors"),
    runway: str = typer.Option("02L", help="Runway end the cameras watch"),
    out: Path = typer.Option(Path("out/demo"), help="Where the demo writes its outputs"),
    epochs: int = typer.Option(10, "--epochs", min=1, max=200,
                               help="Estimator epochs (the schedule is by epochs, not minutes: the same result on a "
                                    "busy machine)"),
    scenarios: int = typer.Option(25, "--scenarios", help="Scenarios to simulate (5 times of day x starts)"),
    clip_seconds: float = typer.Option(8.0, "--clip-seconds", help="Length of the rendered two-camera clip"),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulation and the training"),
    cameras: str = typer.Option(None, "--cameras", help="Comma-separated camera ids (default: WSSS's two paper cameras, "
                                                         "or every camera watching the runway elsewhere)"),
) -> None:
    """Simulate Changi approaches, train, evaluate, build the bundle and run it on a rendered clip (minutes)."""
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from towerkit.workflows.demo import PAPER_CAMERAS, STEPS, DemoConfig, gap_line, run_demo, table_ii_rows
    from towerkit.workflows.evaluate_runs import REFERENCE
    from towerkit.train import RichReporter

    chosen = tuple(c.strip() for c in cameras.split(",") if c.strip()) if cameras else (
        PAPER_CAMERAS if airport == "WSSS" else None)
    config = DemoConfig(airport=airport, runway=runway, cameras=chosen, estimator_epochs=epochs,
                        scenarios=scenarios, clip_seconds=clip_seconds, seed=seed)
    started = time.perf_counter()

    def warn(message: str) -> None:
        console.print(f"[yellow]warning:[/yellow] {escape(message)}")

    # one live bar at a time: the evaluation / render bar runs between steps, training has its own reporter
    bar = Progress(TextColumn("{task.description:<28}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   console=console, transient=True)
    state = {"live": False, "task": None}

    def stop_bar() -> None:
        if state["live"]:
            bar.stop()
            bar.remove_task(state["task"])
            state.update(live=False, task=None)

    def step(name: str, index: int, total: int) -> None:
        stop_bar()
        console.print(f"[bold]\\[{index + 1}/{total}] {name}[/bold]  ({time.perf_counter() - started:.0f} s)")

    def progress(what: str, done: int, total: int) -> None:
        if not state["live"]:
            bar.start()
            state.update(live=True, task=bar.add_task(what, total=total))
        bar.update(state["task"], completed=done, total=total, description=what[:28])

    try:
        result = run_demo(out, config, step=step, train_reporter=lambda: RichReporter(console), notify=warn,
                          progress=progress)
    finally:
        stop_bar()
    report = result.report
    ours = report.method(REFERENCE)
    table = Table("to touchdown", "n", "lat 1e-5 deg", "lon 1e-5 deg", "along m", "cross m", "euclidean m", "paper euclid. m",
                  "multi-view LS m", "CRB rms m", title=f"Table II style: {airport} {runway} test scenarios (learned)")
    for row in table_ii_rows(report, REFERENCE):
        table.add_row(*row.values())
    if ours is not None:
        mape = ours.mape_lat_pct, ours.mape_lon_pct
        table.caption = (f"all {ours.overall.n} frame-sets: euclidean median {ours.overall.euclidean_m.median:.1f} m, "
                         f"p95 {ours.overall.euclidean_m.p95:.1f} m; MAPE lat/lon {mape[0]:.3f}/{mape[1]:.3f} % "
                         f"(paper 0.2 %)")
    console.print(table)
    console.print(f"bundle (onnxruntime) vs evaluated torch model on every test frame-set: at most "
                  f"{result.bundle_gap_m * 1000:.2f} mm apart")
    for label, clip in ((f"{config.detector} detector", result.clip), ("oracle detector (truth + noise model)", result.clip_oracle)):
        median = "-" if clip.median_error_m is None else f"{clip.median_error_m:.0f} m"
        p95 = "-" if clip.p95_error_m is None else f"{clip.p95_error_m:.0f} m"
        console.print(f"rendered clip, {label}: {clip.located}/{clip.frames} frame-sets located "
                      f"({clip.two_cameras} by both cameras), error median {median}, p95 {p95}")
    bins = Table("to touchdown", "frame-sets", f"{config.detector} mean m", f"{config.detector} median m",
                 "oracle mean m", "oracle median m", title="rendered clip per bin, same frame-sets (track filter output)")
    for b in result.clip_bins:
        bins.add_row(b.label, str(b.n), f"{b.detector_mean_m:.1f}", f"{b.detector_median_m:.1f}",
                     f"{b.oracle_mean_m:.1f}", f"{b.oracle_median_m:.1f}")
    console.print(bins)
    console.print(gap_line(result.clip_bins, config.detector), soft_wrap=True)
    where = Table(show_header=False, box=None, title="outputs", title_justify="left")
    for label, path in (("report", result.report_dir / "report.md"), ("metrics", result.report_dir / "metrics.json"),
                        ("bundle", result.bundle), ("annotated video", result.annotated), ("tracks", result.tracks),
                        ("dataset", result.data_dir), ("training run", result.run_dir)):
        where.add_row(label, str(path))
    console.print(where)
    steps = ", ".join(f"{name} {result.seconds.get(name, 0):.0f} s" for name in STEPS)
    console.print(f"done in {time.perf_counter() - started:.0f} s ({steps})")
