"""`towerkit evaluate` and `towerkit benchmark paper`: parse, call towerkit.workflows, print the headline table.

torch loads only when a command runs (imports are inside the functions).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.table import Table
from towerkit.cli.options import root_option
from towerkit.geo.bins import bin_title

console = Console()
benchmark_app = typer.Typer(no_args_is_help=True, help="Benchmarks with a fixed protocol (docs/CONVENTIONS.md section 6).")


def _suite_progress() -> Any:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn("[bold]{task.description:<34}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=console, transient=True)


def _run_with_progress(work: Any) -> Any:
    """Run work(progress_callback) under one rich progress bar over the evaluation steps."""
    with _suite_progress() as bar:
        task = bar.add_task("evaluating", total=None)

        def advance(name: str, done: int, total: int) -> None:
            bar.update(task, completed=done, total=total, description=name)

        return work(advance)


def _summary(output: Any) -> Table:
    """Methods (rows) x distance bins (columns): mean Euclidean error, with the paper and the bound as rows."""
    report = output.report
    labels = [g.label for g in report.nominal[0].by_distance] if report.nominal else []
    table = Table("mean Euclidean error (m)", *(bin_title(label) for label in labels), "n",
                  title=f"test frames of {report.dataset.get('path', 'the dataset')}")
    for m in report.nominal:
        name = f"[bold]{m.method}[/bold]" if m.method == report.reference_method else m.method
        table.add_row(name, *("-" if g.euclidean_m.mean is None else f"{g.euclidean_m.mean:.1f}" for g in m.by_distance),
                      str(m.n_predicted))
    if report.paper_checks:
        table.add_row("paper, Table II", *(f"{c.paper_euclidean_mean_m:g}" for c in report.paper_checks), "")
        table.add_row("bound RMS (all cameras detect)",
                      *("-" if c.bound_horizontal_rms_m is None else f"{c.bound_horizontal_rms_m:.1f}" for c in report.paper_checks), "")
        table.add_row("bound RMS on the profile",
                      *("-" if c.bound_profile_rms_m is None else f"{c.bound_profile_rms_m:.1f}" for c in report.paper_checks), "")
        table.add_row("bound RMS on the path",
                      *("-" if c.bound_path_rms_m is None else f"{c.bound_path_rms_m:.1f}" for c in report.paper_checks), "")
    return table


def _print_checks(output: Any) -> None:
    mark = {True: "[green]pass[/green]", False: "[red]fail[/red]", None: "not measured"}
    for check in output.report.checks:
        console.print(f"{mark[check.passed]}: {check.name}", soft_wrap=True)


def evaluate(
    model: Path = typer.Option(None, "--model", help="Trained run directory (model.safetensors, config.json)"),
    data: Path = typer.Option(None, "--data", help="Dataset directory; its test scenarios are scored"),
    out: Path = typer.Option(..., "--out", help="Report directory to write (report.md, metrics.json, PNG figures)"),
    recorded: Path = typer.Option(None, "--recorded", help="Recording directory (docs/DATASET.md, Recorded data) "
                                  "to score instead of --data: camera boxes against ADS-B / multilateration truth"),
    bundle: Path = typer.Option(None, "--bundle", help="With --recorded: a bundle (.tkb or directory) to score, "
                                "through onnxruntime, instead of or beside --model"),
    extra: list[str] = typer.Option([], "--extra", help="More runs to score beside it, as NAME=RUN_DIR"),
    baselines: bool = typer.Option(True, "--baselines/--no-baselines", help="Geometric and monocular baselines"),
    bound: bool = typer.Option(True, "--bound/--no-bound", help="Per-frame Cramer-Rao bound (not on a recording)"),
    robustness: bool = typer.Option(True, "--robustness/--no-robustness", help="Camera missing, miscalibration, noise x2"),
    track: bool = typer.Option(True, "--track/--no-track", help="Also score the model through the causal track filter"),
    ood: bool = typer.Option(False, "--ood", help="Also re-fly the test scenarios off the nominal approach (OUT/ood/, "
                             "minutes) and score the runs against the geometric baselines there"),
    reuse: bool = typer.Option(False, "--reuse", help="With --ood: keep OUT/ood/* datasets whose manifest matches"),
    box_scale: bool = typer.Option(False, "--box-scale", help="Also score the test boxes scaled by 0.95-1.05 in width "
                                   "and in height, before and after a per-camera correction fitted on the run's first "
                                   "validation approach (no training; minutes)"),
    root: Path = root_option(),
) -> None:
    """Score a trained model on a dataset's test scenarios (or a recording) against the paper, the baselines and the bound."""
    from rich.markup import escape

    from towerkit.descriptors import Registry
    from towerkit.errors import DataError
    from towerkit.evaluate.suite import SuiteOptions
    from towerkit.workflows.evaluate_runs import REFERENCE, evaluate_runs

    if (data is None) == (recorded is None):
        raise DataError("give exactly one of --data DATASET_DIR and --recorded RECORDING_DIR")
    if bundle is not None and recorded is None:
        raise DataError("--bundle scores a recording: pass --recorded RECORDING_DIR (datasets take --model)")
    if box_scale and (recorded is not None or model is None):
        raise DataError("--box-scale scores a run on a dataset's test scenarios: pass --model RUN_DIR --data DATASET_DIR")
    if ood and recorded is not None:
        raise DataError("--ood re-flies a simulated dataset's test scenarios: pass --data DATASET_DIR, not --recorded")
    if model is None and bundle is None:
        raise DataError("give the model to score: --model RUN_DIR" + (" or --bundle FILE.tkb" if recorded else ""))
    models = {} if model is None else {REFERENCE: model}
    for item in extra:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise DataError(f"--extra must be NAME=RUN_DIR (got {item!r})")
        models[name] = Path(path)
    options = SuiteOptions(
        baselines=baselines, bound=bound, camera_missing=robustness,
        miscalibration_deg=SuiteOptions().miscalibration_deg if robustness else (),
        noise_factor=SuiteOptions().noise_factor if robustness else None, track=track,
    )
    registry = Registry.discover(root)
    for run_dir in models.values():
        registry = registry.with_run(run_dir)  # cameras the tree lacks come from the runs' own copies
    if recorded is not None:
        from towerkit.workflows.evaluate_recorded import evaluate_recorded

        err = Console(stderr=True)

        def warn(message: str) -> None:
            err.print(f"[yellow]warning:[/yellow] {escape(message)}", soft_wrap=True)

        output = _run_with_progress(lambda progress: evaluate_recorded(
            recorded, out, models, bundle, options, registry, progress, warn))
    elif not ood and not box_scale:
        output = _run_with_progress(lambda progress: evaluate_runs(models, data, out, options, registry, progress))
    else:
        from towerkit.workflows.evaluate_runs import write_output

        output = _run_with_progress(lambda progress: evaluate_runs(models, data, None, options, registry, progress))
        if ood:
            from towerkit.workflows.ood import OodConfig, run_ood, with_ood

            result = _run_with_progress(lambda progress: run_ood(models, data, out, output, OodConfig(reuse=reuse),
                                                                 options, registry, progress))
            output = with_ood(output, result)
        if box_scale:
            from towerkit.workflows.box_scale import run_box_scale, with_box_scale

            scaled = _run_with_progress(lambda progress: run_box_scale(models, data, output, options=options,
                                                                       registry=registry, progress=progress))
            output = with_box_scale(output, scaled)
        write_output(out, output, models)
    console.print(_summary(output))
    _print_checks(output)
    console.print(f"wrote {out / 'report.md'}, {out / 'metrics.json'} and figures", soft_wrap=True)


@benchmark_app.command("paper")
def paper(
    out: Path = typer.Option(..., "--out", help="Report directory (also holds data/ and runs/)"),
    quick: bool = typer.Option(False, "--quick", help="Reduced protocol (10 scenarios, short training): minutes"),
    data: Path = typer.Option(None, "--data", help="Reuse this dataset directory instead of simulating"),
    model: Path = typer.Option(None, "--model", help="Reuse this trained run instead of training the two-view model"),
    one_view: bool = typer.Option(True, "--one-view/--no-one-view",
                                  help="Also train the one-camera model and the two-camera model of the same budget"),
    robustness: bool = typer.Option(True, "--robustness/--no-robustness",
                                    help="The retrained robustness rows (wrong descriptors in training, a bumped camera)"),
    paper_architecture: bool = typer.Option(
        True, "--paper-architecture/--no-paper-architecture",
        help="Also train the paper's own network (--anchor none) on the reference schedule: its Table II row"),
    development_seed: bool = typer.Option(False, "--development-seed",
                                          help="Run on the development seed the defaults were chosen on (not held out)"),
    reuse: bool = typer.Option(False, "--reuse", help="Reuse OUT/data and OUT/runs/* of an earlier run (re-score only)"),
    ood: bool = typer.Option(True, "--ood/--no-ood",
                             help="The out-of-distribution stage: test scenarios re-flown off the nominal approach"),
    fleet: bool = typer.Option(True, "--fleet/--no-fleet",
                               help="The mixed-fleet stage: a model trained on the fleet mix, Table II per type with "
                                    "and without the type input"),
    box_scale: bool = typer.Option(True, "--box-scale/--no-box-scale",
                                   help="The box-scale sensitivity stage (test boxes scaled 0.95-1.05, and the fitted "
                                        "per-camera correction; no training)"),
    video: bool = typer.Option(True, "--video/--no-video",
                               help="The video stage: test approaches rendered at 30 fps, the detector of `towerkit "
                                    "run`, the model and the track filter on its boxes, the oracle beside it"),
    root: Path = root_option(),
    threads: int = typer.Option(2, "--threads", min=1, max=64,
                                help="torch CPU threads (1 trains faster when other jobs share the cores)"),
) -> None:
    """Run the paper protocol (docs/CONVENTIONS.md section 6): simulate, train, evaluate, baselines, bound, robustness."""
    from towerkit.descriptors import Registry
    from towerkit.workflows.benchmark import BenchmarkConfig, run_paper_benchmark
    from towerkit.train import RichReporter

    overrides: dict[str, Any] = {"data_dir": data, "model_dir": model, "reuse": reuse, "threads": threads}
    if development_seed:
        overrides.update(BenchmarkConfig.development_seed_overrides(quick))
    if not one_view:
        overrides.update(one_view_cameras=(), same_budget_two_view=False)
    if not robustness:
        overrides["robustness"] = None
    if not paper_architecture:
        overrides["paper_architecture"] = False
    if not ood:
        overrides["ood"] = None
    if not fleet:
        overrides["fleet"] = None
    if not box_scale:
        overrides["box_scale"] = None
    if not video:
        overrides["video"] = None
    config = BenchmarkConfig.quick_config(**overrides) if quick else BenchmarkConfig.paper(**overrides)
    registry = Registry.discover(root)

    def stage(name: str, done: int, total: int) -> None:
        if name != "done":
            console.rule(f"[{done + 1}/{total}] {name}")

    def work(progress: Any) -> Any:
        return run_paper_benchmark(out, config, registry, stage, lambda: RichReporter(console), progress)

    outcome = _run_staged(work)
    console.print(_summary(outcome.output))
    _print_checks(outcome.output)
    timing = ", ".join(f"{k} {v / 60:.1f} min" for k, v in outcome.seconds.items())
    console.print(f"wrote {out / 'report.md'} ({timing})", soft_wrap=True)


def _run_staged(work: Any) -> Any:
    """The evaluation stage gets its own progress bar; training stages use the trainer's bars (one live display
    at a time), so the bar is created lazily on the first evaluation step."""
    state: dict[str, Any] = {}

    def progress(name: str, done: int, total: int) -> None:
        if "bar" not in state:
            state["bar"] = _suite_progress()
            state["bar"].start()
            state["task"] = state["bar"].add_task("evaluating", total=total)
        state["bar"].update(state["task"], completed=done, total=total, description=name)
        if name == "done":
            state.pop("bar").stop()

    try:
        return work(progress)
    finally:
        if "bar" in state:
            state["bar"].stop()
