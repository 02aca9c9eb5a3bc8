"""`towerkit bundle verify | inspect`: parse, call towerkit.bundle, print with rich (the tower side: onnxruntime, no
torch). `towerkit bundle build` needs torch and lives in towerkit.cli.bundle_build.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from towerkit.cli.options import print_json
from towerkit.errors import BundleError

app = typer.Typer(no_args_is_help=True, help="Per-airport deployment bundles (ONNX models, descriptors, manifest).")
console = Console()


@app.command("verify")
def verify(
    bundle: Path = typer.Argument(..., help="Bundle directory or zip"),
    threads: int = typer.Option(1, "--threads", help="onnxruntime threads"),
) -> None:
    """Check a bundle: files and checksums, schemas, models load, smoke inference matches, detector installed."""
    from rich.markup import escape

    from towerkit.bundle.verify import verify_bundle

    report = verify_bundle(bundle, threads)
    table = Table("check", "result", "detail", title=f"bundle {bundle}")
    for check in report.checks:
        table.add_row(check.name, "[green]ok[/green]" if check.ok else "[red]FAILED[/red]", escape(check.detail))
    console.print(table)
    failure = report.first_failure
    if failure is not None:
        raise BundleError(f"{bundle}: {failure.name}: {failure.detail}")


@app.command("inspect")
def inspect(
    bundle: Path = typer.Argument(..., help="Bundle directory or zip"),
    as_json: bool = typer.Option(False, "--json", help="Print the manifest and the detector settings as JSON"),
) -> None:
    """Summarise a bundle: airport, cameras, models, detector, training data, test metrics and the validation
    sigma table its track filter and box EKF trust (one camera alone apart, when the run scored it)."""
    from rich.markup import escape

    from towerkit.bundle.inspect import summary_rows
    from towerkit.bundle.load import open_bundle

    opened = open_bundle(bundle)
    if as_json:
        print_json({"manifest": opened.manifest.model_dump(mode="json"), "detector": opened.detector.model_dump(mode="json"),
                    "summary": {title: dict(rows) for title, rows in summary_rows(opened).items()}})
        return
    sections = summary_rows(opened)
    for title, rows in sections.items():
        table = Table(show_header=False, title=title, title_justify="left", box=None, pad_edge=False)
        table.add_column(style="bold")
        table.add_column()
        for key, value in rows:
            table.add_row(escape(key), escape(value))
        console.print(table)
        console.print()
