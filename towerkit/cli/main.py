"""The `towerkit` CLI: registers one typer group per stage; every command maps TowerkitError to exit 2."""

from __future__ import annotations

import typer

from towerkit import __version__
from towerkit.cli import airport, camera, demo
from towerkit.cli.errors import report_and_exit

app = typer.Typer(
    no_args_is_help=True,
    help="towerkit: aircraft positions on final approach from digital-tower cameras.",
    pretty_exceptions_enable=False,
)
app.add_typer(airport.app, name="airport")
app.add_typer(camera.app, name="camera")
app.command("demo")(demo.demo)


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
