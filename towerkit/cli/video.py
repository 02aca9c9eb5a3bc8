"""`towerkit benchmark video`: the video stage of `benchmark paper` on a finished benchmark directory
(towerkit.workflows.video), for a re-score or a first video table without re-running the protocol."""

from __future__ import annotations

from pathlib import Path

import typer

from towerkit.cli.options import root_option


def benchmark_video(
    source: Path = typer.Option(..., "--from", help="A finished `towerkit benchmark paper` directory (data/, "
                                "runs/learned/, metrics.json; only read)"),
    out: Path = typer.Option(..., "--out", help="Report directory: metrics.json and report.md with the video "
                             "section, the figures, the stream cache under OUT/video/"),
    reuse: bool = typer.Option(False, "--reuse", help="Read streams back from OUT/video/ where their content hash "
                               "matches (re-score without re-rendering)"),
    scenario: list[str] = typer.Option([], "--scenario", help="Only these test scenarios (repeatable; default all)"),
    start_nm: float = typer.Option(None, "--start-nm", min=0.01, help="Start each approach this close to touchdown "
                                   "(a short check; default: the whole approach)"),
    seconds: float = typer.Option(None, "--seconds", min=0.01, help="Render this long from the start (a short check)"),
    threads: int = typer.Option(2, "--threads", min=1, max=64, help="Worker processes over the (scenario, camera) streams"),
    root: Path = root_option(),
) -> None:
    """Render the test approaches, run the detector of `towerkit run`, the model and the track filter, and write the
    video Table II (contrast and oracle rows, box errors, stage times) beside the box-level one."""
    from rich.console import Console

    from towerkit.cli.evaluate import _run_with_progress
    from towerkit.descriptors import Registry
    from towerkit.workflows.video import VideoConfig, run_video_benchmark

    console = Console()
    config = VideoConfig(scenarios=tuple(scenario), start_nm=start_nm, max_seconds=seconds, reuse=reuse)
    registry = Registry.discover(root)
    report = _run_with_progress(lambda progress: run_video_benchmark(source, out, config, registry, progress, threads))
    video = report.video
    if video is not None and video.status == "scored":
        head = " | ".join(f"{label:>9}" for label in video.labels)
        console.print(f"mean Euclidean error (m) per bin: {head}", soft_wrap=True)
        for row in video.rows:
            cells = " | ".join(f"{'-' if b.euclidean_m.mean is None else f'{b.euclidean_m.mean:.1f}':>9}" for b in row.bins)
            console.print(f"{row.name:<33}{cells}", soft_wrap=True)
    elif video is not None:
        console.print(f"video stage not run: {video.reason}", soft_wrap=True)
    for check in report.checks:
        if check.name.startswith("video:"):
            mark = {True: "pass", False: "fail", None: "not measured"}[check.passed]
            console.print(f"{mark}: {check.name} ({check.detail})", soft_wrap=True)
    console.print(f"wrote {out / 'report.md'} and {out / 'metrics.json'}", soft_wrap=True)
