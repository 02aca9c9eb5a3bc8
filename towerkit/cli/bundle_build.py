"""`towerkit bundle build`: export a training run to a bundle (torch side, towerkit.export).

Registered on the `bundle` group by towerkit.cli.main as a train-side command: without `towerkit[train]` it stops
with one line naming the extra (towerkit.cli.extras); `bundle verify | inspect` (towerkit.cli.bundle) need no torch.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from towerkit.cli.options import root_option
from towerkit.errors import BundleError, first_validation_problem

console = Console()


def _camera_settings(items: list[str]) -> dict[str, dict]:
    """`CAM:key=value` items -> {camera_id: {key: value}}."""
    from towerkit.detect.settings import parse_settings

    grouped: dict[str, list[str]] = {}
    for item in items:
        camera_id, sep, setting = item.partition(":")
        if not sep or not camera_id:
            raise BundleError(f"--camera-setting must be CAMERA_ID:key=value; received {item!r}")
        grouped.setdefault(camera_id, []).append(setting)
    return {camera_id: parse_settings(values) for camera_id, values in grouped.items()}


def build(
    model: Path = typer.Option(..., "--model", help="Training run directory (model.safetensors + config.json)"),
    out: Path = typer.Option(..., "--out", help="Bundle to write: a directory, or a zip when the name ends .zip"),
    as_zip: bool = typer.Option(False, "--zip", help="Write a zip archive whatever the name"),
    detector: str = typer.Option("contrast", "--detector", help="Detector backend name (see `towerkit detectors list`)"),
    setting: list[str] = typer.Option([], "--setting", help="Detector setting key=value (repeatable)"),
    camera_setting: list[str] = typer.Option([], "--camera-setting", help="Per-camera setting CAM:key=value"),
    mode: str = typer.Option("roi", "--mode", help="roi (tiles, then ROI around the aircraft), tiled, direct or auto"),
    tiling: list[str] = typer.Option([], "--tiling", help="Tiling setting key=value, e.g. roi_tile_px=192"),
    root: Path = root_option(),
    force: bool = typer.Option(False, "--force", help="Replace an existing bundle at --out"),
) -> None:
    """Export a trained model to ONNX (checked against torch) and write a bundle for its airport and cameras."""
    from pydantic import ValidationError

    from towerkit.export import build_bundle
    from towerkit.detect.spec import DetectorSpec
    from towerkit.detect.settings import parse_settings

    try:
        spec = DetectorSpec(backend=detector, settings=parse_settings(setting), camera_settings=_camera_settings(camera_setting),
                            mode=mode, tiling=parse_settings(tiling))
    except ValidationError as exc:
        raise BundleError(f"detector options: {first_validation_problem(exc)}") from None
    from towerkit.detect.registry import default_registry

    if spec.backend not in default_registry().names():
        default_registry().entry(spec.backend)  # unknown names fail here, listing the installed backends
        raise BundleError(f"--detector {spec.backend}: a bundle needs an installed backend (an entry point of "
                          "towerkit.detectors, docs/DETECTORS.md), not a module:callable tried from the working directory")
    with console.status("exporting ONNX and checking parity with torch..."):
        result = build_bundle(model, out, spec, root, as_zip=True if as_zip else None, overwrite=force)
    manifest = result.manifest
    total = sum(f.size_bytes for f in manifest.files)
    console.print(f"wrote {result.path} ({'zip' if result.path.is_file() else 'directory'}, {len(manifest.files) + 1} files, "
                  f"{total / 1024:.0f} KiB): {manifest.airport.icao} {manifest.airport.runway}, cameras "
                  f"{', '.join(manifest.camera_ids)}, detector {spec.backend} ({spec.mode})")
    console.print(f"ONNX vs torch on the smoke batch: features {result.parity_features:.1e}, "
                  f"estimate {result.parity_estimate:.1e} (allowed 1e-05)")
