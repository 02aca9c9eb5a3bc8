"""`towerkit demo`: the main job on the embedded default airport (Changi)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

console = Console()


def demo(
    airport: str = typer.Option("WSSS", help="Airport ICAO of the embedded descriptors"),
    out: Path = typer.Option(Path("out/demo"), help="Where the demo writes its outputs"),
) -> None:
    """Validate and summarise the airport and its cameras (later stages extend this to the whole pipeline)."""
    from towerkit.cli import airport as airport_cli
    from towerkit.cli import camera as camera_cli
    from towerkit.descriptors import Registry

    registry = Registry.default()
    airport_cli.show(airport, root=registry.root)
    for camera in registry.cameras_at(airport):
        camera_cli.coverage(camera.id, span_m=camera_cli.B738_SPAN_M, root=registry.root)
