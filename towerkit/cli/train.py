"""`towerkit train` and the `camera add` / `camera remove` / `camera register` commands: parse, call towerkit.train,
print.

torch loads only when one of these commands runs (the imports are inside the functions).
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

from towerkit.camera.usable import ONLY_WHEN_ALONE_PX
from towerkit.cli.camera import AIM_OPTION, AT_OPTION, FPS_OPTION, FX_OPTION, HFOV_OPTION, ROLL_OPTION, SIZE_OPTION, new_camera
from towerkit.cli.options import SEED_HELP, root_option
from towerkit.descriptors import Registry
from towerkit.geo.bins import bin_title

console = Console()


class Anchor(str, Enum):
    """`--anchor` choices (NetworkConfig.anchor)."""

    geometric = "geometric"
    relative = "relative"
    none = "none"


#: `--anchor`'s default: NetworkConfig().anchor (written out so this module imports no torch on a tower install;
#: tests/test_anchored_model.py holds the two equal).
DEFAULT_ANCHOR = Anchor.relative


def _bins_table(title: str, summary: dict[str, Any]) -> Table:
    table = Table("to touchdown", "n", "along m", "cross m", "euclidean m", title=title)
    for row in summary.get("bins", []):
        table.add_row(
            bin_title(row["bin_nm"]), str(row["n"]),
            *(f"{row[f'{k}_mean']:.1f} +- {row[f'{k}_std']:.1f}" for k in ("along_m", "cross_m", "euclidean_m")),
        )
    table.caption = (
        f"all: mean {summary.get('mean_error_m', float('nan')):.1f} m, median {summary.get('median_error_m', float('nan')):.1f} m, "
        f"p95 {summary.get('p95_error_m', float('nan')):.1f} m (n={summary.get('n', 0)})"
    )
    return table


def train(
    data: Path = typer.Option(..., "--data", help="Dataset directory written by `towerkit simulate`"),
    out: Path = typer.Option(..., "--out", help="Run directory to write (model.safetensors, config.json, history.csv)"),
    epochs: int = typer.Option(None, "--epochs", help="Max estimator epochs (calibration N/4, --finetune N/8; default 60)"),
    seed: int = typer.Option(0, "--seed", help=SEED_HELP),
    with_height: bool = typer.Option(False, "--with-height", help="Also predict ellipsoidal height"),
    anchor: Anchor = typer.Option(
        DEFAULT_ANCHOR, "--anchor",
        help="relative: the cameras' geometric fix (from their descriptors) plus a learned correction that cannot "
             "see where the aircraft is; geometric: a correction from all features; none: the paper's network, "
             "which learns the geometry (and the path) from the data (docs/TRAINING.md, Anchored estimators)",
    ),
    batch_size: int = typer.Option(512, "--batch-size", help="Mini-batch size"),
    max_minutes: float = typer.Option(None, "--max-minutes", help="Wall-clock budget (makes runs non-reproducible)"),
    samples_per_epoch: int = typer.Option(None, "--samples-per-epoch", help="Frame-sets drawn per epoch (default 50000; 0 = all)"),
    val_scenarios: int = typer.Option(3, "--val-scenarios", help="Train scenarios held out for validation"),
    finetune: bool = typer.Option(False, "--finetune/--no-finetune", help="Joint fine-tune after the estimator"),
    threads: int = typer.Option(2, "--threads", help="torch CPU threads"),
    root: Path = root_option(),
) -> None:
    """Train the calibration nets and the LSTM estimator on a dataset, validating on held-out scenarios."""
    from towerkit.descriptors import Registry
    from towerkit.model import NetworkConfig
    from towerkit.data import load_dataset
    from towerkit.train import RichReporter, TrainConfig, resolve_airport
    from towerkit.train import train as run_training
    from towerkit.train.resolve import dataset_cameras

    dataset = load_dataset(data)
    registry = Registry.discover(root)
    airport, runway = resolve_airport(dataset, registry)
    config = training_config(TrainConfig(), epochs, seed, batch_size, max_minutes, samples_per_epoch, val_scenarios,
                             finetune, threads)
    console.print(f"training on {data}: {len(dataset.frames)} frame-sets, cameras {list(dataset.frames.camera_ids)}")
    with RichReporter(console) as reporter:
        result = run_training(dataset, airport, runway, out, config, NetworkConfig(with_height=with_height, anchor=anchor.value), reporter,
                              dataset_cameras(dataset, registry))
    for phase in result.metrics["phases"]:
        console.print(
            f"{phase['name']}: {phase['epochs_run']} epochs, best epoch {phase['best_epoch']}, {phase['stopped']}, "
            f"{phase['seconds']:.0f} s"
        )
    if "test" in result.metrics:
        console.print(_bins_table("test scenarios", result.metrics["test"]))
    console.print(f"wrote {out} in {result.seconds / 60:.1f} min")


def training_config(
    base: Any, epochs: int | None, seed: int, batch_size: int, max_minutes: float | None,
    samples_per_epoch: int | None, val_scenarios: int, finetune: bool, threads: int,
) -> Any:
    """TrainConfig from the CLI options (--epochs N scales the default schedule)."""
    from towerkit.train.config import FINETUNE

    update: dict[str, Any] = {
        "seed": seed, "batch_size": batch_size, "max_minutes": max_minutes, "val_scenarios": val_scenarios,
        "threads": threads,
    }
    if samples_per_epoch is not None:
        update["samples_per_epoch"] = samples_per_epoch if samples_per_epoch > 0 else None
    if epochs is not None:
        update["estimator"] = base.estimator.model_copy(update={"epochs": epochs})
        update["calibration"] = base.calibration.model_copy(update={"epochs": max(1, round(epochs / 4))})
    if finetune:
        epochs_ft = FINETUNE.epochs if epochs is None else max(1, round(epochs / 8))
        update["finetune"] = FINETUNE.model_copy(update={"epochs": epochs_ft})
    else:
        update["finetune"] = base.finetune.model_copy(update={"epochs": 0})
    return type(base).model_validate({**base.model_dump(), **{k: v for k, v in update.items()}})


def camera_add(
    camera: str = typer.Argument(..., help="The new camera: its descriptor (YAML) or its id in the descriptor tree"),
    model: Path = typer.Option(..., "--model", help="Trained run directory"),
    out: Path = typer.Option(..., "--out", help="New run directory to write"),
    data: Path = typer.Option(None, "--data", help="Dataset directory holding boxes for the new camera"),
    observations: Path = typer.Option(None, "--observations", help="Recorded detections + truth CSV"),
    epochs: int = typer.Option(None, "--epochs", help="Max epochs of stage 2, the alignment to the frozen "
                               "estimator (default 7; it runs only for an estimator that reads the learned features)"),
    seed: int = typer.Option(0, "--seed", help=SEED_HELP),
    max_minutes: float = typer.Option(None, "--max-minutes", help="Wall-clock budget"),
    threads: int = typer.Option(2, "--threads", help="torch CPU threads"),
    root: Path = root_option(),
) -> None:
    """Add a camera to a trained model, training only its calibration net (the rest stays bit-identical)."""
    from towerkit.descriptors import Registry, load_camera
    from towerkit.errors import DataError
    from towerkit.train import AddCameraConfig, RichReporter, add_camera

    if (data is None) == (observations is None):
        raise DataError("give exactly one of --data DATASET_DIR or --observations CSV")
    path = Path(camera)
    if path.suffix in (".yaml", ".yml") or path.is_file():
        descriptor = load_camera(path)
    else:  # an id: the descriptor tree first, else the copy the model's run directory carries
        descriptor = Registry.discover_for_run(root, model).camera(camera)
    base = AddCameraConfig()
    update: dict[str, Any] = {"seed": seed, "max_minutes": max_minutes, "threads": threads}
    if epochs is not None:
        update["phase"] = {**base.phase.model_dump(), "epochs": epochs}
    config = AddCameraConfig.model_validate({**base.model_dump(), **update})
    with RichReporter(console) as reporter:
        result = add_camera(model, descriptor, data or observations, out, config, reporter)
    name = descriptor.id
    if result.min_box_width_px >= ONLY_WHEN_ALONE_PX:
        # With the camera used only when alone, "with" equals "without" on frames the others saw: say so instead.
        console.print(_bins_table(f"held-out frames the other cameras saw (unchanged: {name} is not used there)",
                                  result.without_camera))
        console.print(f"{name} usable range (chosen on validation frames): only when no other camera saw the "
                      "aircraft; with the others it made some distance bin worse", soft_wrap=True)
    else:
        console.print(_bins_table(f"held-out frames without {name}", result.without_camera))
        console.print(_bins_table(f"same frames with {name}", result.with_camera))
        if result.min_box_width_px > 0.0:
            console.print(f"{name} usable range (chosen on validation frames): boxes >= {result.min_box_width_px:g} px "
                          "wide, or whenever no other camera saw the aircraft", soft_wrap=True)
        else:
            console.print(f"{name} usable range (chosen on validation frames): every box", soft_wrap=True)
    console.print(_bins_table(f"{name} alone", result.camera_alone))
    console.print(f"wrote {out} in {result.seconds:.0f} s")


def camera_finetune(
    model: Path = typer.Argument(..., help="Trained run directory"),
    out: Path = typer.Option(..., "--out", help="New run directory to write"),
    recorded: Path = typer.Option(None, "--recorded", help="Recording directory (docs/DATASET.md, Recorded data): "
                                  "this tower's detections with surveillance truth"),
    observations: Path = typer.Option(None, "--observations", help="Or a recorded detections + truth CSV"),
    camera: list[str] = typer.Option([], "--camera", help="Fine-tune this camera's calibration net (repeat; "
                                     "default: every camera the recording has boxes of)"),
    epochs: int = typer.Option(None, "--epochs", min=1, help="Max epochs (default 8)"),
    seed: int = typer.Option(0, "--seed", help=SEED_HELP),
    threads: int = typer.Option(2, "--threads", min=1, max=256, help="torch CPU threads"),
) -> None:
    """Fine-tune the calibration nets on a recording with truth; the estimator stays frozen (the paper's future
    work). Before / after figures are on held-out blocks of the recording."""
    from rich.markup import escape

    from towerkit.train import RichReporter
    from towerkit.train.finetune import FinetuneConfig
    from towerkit.workflows.finetune import finetune_run

    err = Console(stderr=True)
    base = FinetuneConfig()
    update: dict[str, Any] = {"seed": seed, "threads": threads, "cameras": tuple(camera)}
    if epochs is not None:
        update["phase"] = {**base.phase.model_dump(), "epochs": epochs}
    config = FinetuneConfig.model_validate({**base.model_dump(), **update})
    with RichReporter(console) as reporter:
        result = finetune_run(model, out, recorded, observations, config,
                              lambda m: err.print(f"[yellow]warning:[/yellow] {escape(m)}", soft_wrap=True), reporter)
    console.print(_bins_table("held-out blocks, before", result.before))
    console.print(_bins_table(f"same frames, {', '.join(result.cameras)} fine-tuned", result.after))
    console.print(f"wrote {out} in {result.seconds:.0f} s")


def camera_remove(
    camera_id: str = typer.Argument(..., help="Camera id to drop"),
    model: Path = typer.Option(..., "--model", help="Trained run directory"),
    out: Path = typer.Option(..., "--out", help="New run directory to write"),
) -> None:
    """Remove a camera from a trained model (the estimator handles any camera count)."""
    from towerkit.train import remove_camera

    config = remove_camera(model, camera_id, out)
    console.print(f"wrote {out}: cameras {list(config.camera_ids)}")


def camera_register(
    camera_id: str = typer.Argument(..., help="New camera id, a lowercase slug"),
    model: Path = typer.Option(..., "--model", help="Trained run directory to add the camera to"),
    out: Path = typer.Option(..., "--out", help="New run directory to write"),
    at: str = AT_OPTION,
    hfov: float = HFOV_OPTION,
    fx: float = FX_OPTION,
    size: str = SIZE_OPTION,
    aim_nm: float = AIM_OPTION,
    roll: float = ROLL_OPTION,
    fps: float = FPS_OPTION,
    observations: Path = typer.Option(None, "--observations", help="Recorded detections + truth CSV of the camera"),
    data: Path = typer.Option(None, "--data", help="Or a dataset directory (the camera's boxes are simulated)"),
    epochs: int = typer.Option(None, "--epochs", help="Max add-camera epochs (default 6)"),
    seed: int = typer.Option(0, "--seed", help="Seed of the add-camera training (same seed + data -> same weights)"),
    threads: int = typer.Option(2, "--threads", help="torch CPU threads"),
    root: Path = root_option(),
    descriptor: Path = typer.Option(None, "--descriptor", help="Camera YAML to write (default: ROOT/cameras/<ICAO>/<ID>.yaml)"),
    force: bool = typer.Option(False, "--force", help="Replace an existing camera YAML"),
) -> None:
    """`camera new` + validate + `camera add` in one step: the model's airport and runway, recorded boxes."""
    from towerkit.train import read_config

    config = read_config(model)
    path = new_camera(camera_id, config.airport.icao, config.airport.runway, at, hfov, fx, size, aim_nm, roll, fps,
                      root, descriptor, force, Registry.discover_for_run(root, model))
    camera_add(str(path), model, out, data, observations, epochs, seed, None, threads, root)
