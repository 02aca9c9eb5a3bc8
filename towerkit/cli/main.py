"""The `towerkit` CLI: registers one typer group per stage; every command maps TowerkitError to exit 2.

Tower commands (airport, camera validate/list/coverage, detect, detectors, bundle verify/inspect, run) need only the
base install; train-side commands are registered through `train_side` (towerkit.cli.extras), which stops them with
one line naming `pip install 'towerkit[train]'` when the training extra is missing. No CLI module imports torch at
module level (tests/test_layering.py), so `towerkit --help` works on a tower.
"""

from __future__ import annotations

import typer

from towerkit import __version__
from towerkit.cli import airport, camera, demo, detect
from towerkit.cli import bundle as bundle_cli
from towerkit.cli import box_scale as box_scale_cli
from towerkit.cli import bundle_build
from towerkit.cli import detect_errors as detect_errors_cli
from towerkit.cli import evaluate as evaluate_cli
from towerkit.cli import render as render_cli
from towerkit.cli import run as run_cli
from towerkit.cli import simulate as simulate_cli
from towerkit.cli import train as train_cli
from towerkit.cli import video as video_cli
from towerkit.cli.errors import report_and_exit
from towerkit.cli.extras import train_side, train_side_group

app = typer.Typer(
    no_args_is_help=True,
    help="towerkit: aircraft positions on final approach from digital-tower cameras.",
    pretty_exceptions_enable=False,
)
app.add_typer(airport.app, name="airport")
app.add_typer(camera.app, name="camera")
camera.app.command("add")(train_side("camera add", train_cli.camera_add))
camera.app.command("remove")(train_side("camera remove", train_cli.camera_remove))
camera.app.command("finetune")(train_side("camera finetune", train_cli.camera_finetune))
camera.app.command("register")(train_side("camera register", train_cli.camera_register))
camera.app.command("box-scale")(train_side("camera box-scale", box_scale_cli.camera_box_scale))
app.command("demo")(train_side("demo", demo.demo))
app.command("detect")(detect.detect)
app.command("detect-eval")(detect.detect_eval)
app.add_typer(detect.detectors_app, name="detectors")
app.add_typer(bundle_cli.app, name="bundle")
bundle_cli.app.command("build")(train_side("bundle build", bundle_build.build))
app.command("run")(run_cli.run)
app.command("simulate")(train_side("simulate", simulate_cli.simulate))
app.command("train")(train_side("train", train_cli.train))
app.command("evaluate")(train_side("evaluate", evaluate_cli.evaluate))
evaluate_cli.benchmark_app.command("video")(video_cli.benchmark_video)
app.add_typer(train_side_group(evaluate_cli.benchmark_app, "benchmark"), name="benchmark")
app.add_typer(train_side_group(render_cli.app, "render"), name="render")
app.add_typer(train_side_group(detect_errors_cli.app, "detect-errors"), name="detect-errors")


def _version(value: bool) -> None:
    if value:
        print(f"towerkit {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit"),
) -> None:
    """towerkit: aircraft positions on final approach from digital-tower cameras."""


def main() -> None:
    """Console entry point."""
    try:
        app()
    except SystemExit:
        raise
    except BaseException as error:  # noqa: BLE001 - the CLI boundary
        report_and_exit(error)
