"""Run directories: `model.safetensors` + `config.json`, written atomically, checked fully on load.

config.json records what the weights were made for (camera ids in slot order with their descriptor sha256 and image
size, the airport ICAO/runway/sha256 and descriptor), the normalisation constants, the network and training
configuration, a dataset summary, the towerkit version and the sha256 of the weights file. Loading refuses, with a
ModelMismatchError naming the difference, weights that do not match their config.json or a model asked to serve
cameras or an airport other than its own. A model can never be silently paired with the wrong camera or airport.

RUN_DIR/descriptors/ (a descriptor tree: airports/<ICAO>.yaml, cameras/<ICAO>/<id>.yaml) carries the descriptors
the model was made with, so `evaluate`, `camera add` and `bundle build` work from any directory
(Registry.with_run).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any

import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from safetensors import SafetensorError
from safetensors.torch import load as load_safetensors_bytes
from safetensors.torch import save as save_safetensors_bytes

from towerkit import __version__
from towerkit.descriptors import Airport, Camera, Registry, descriptor_sha256
from towerkit.descriptors.registry import RUN_DESCRIPTORS_DIR
from towerkit.descriptors.writing import tree_files
from towerkit.errors import ModelMismatchError, first_validation_problem
from towerkit.files import write_bytes_atomic, write_json_atomic, write_text_atomic
from towerkit.model import CameraShape, NetworkConfig, PositionModel
from towerkit.positioning.box_scale import NO_SCALE, BoxScale

SCHEMA_VERSION = 1
WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"


class CameraRecord(BaseModel):
    """One camera slot of a model."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    id: str
    sha256: str
    width_px: int
    height_px: int
    #: Usable range (towerkit.camera.usable): the view is left out below this box width when another camera saw
    #: the aircraft; chosen on validation frames by add-camera, 0 = always used.
    min_box_width_px: Annotated[float, Field(ge=0.0)] = 0.0
    #: Box-scale correction (width, height factors) applied to this camera's boxes before the estimator
    #: (towerkit.positioning.box_scale; fitted by `towerkit camera box-scale`); (1, 1) = none.
    box_scale: BoxScale = NO_SCALE


class AirportRecord(BaseModel):
    """The airport and runway a model predicts positions at (the descriptor is kept so inference needs no registry)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    icao: str
    runway: str
    sha256: str
    descriptor: dict[str, Any]


class RunConfig(BaseModel):
    """Everything config.json holds."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: int = SCHEMA_VERSION
    towerkit_version: str = __version__
    cameras: tuple[CameraRecord, ...]
    airport: AirportRecord
    with_height: bool
    network: NetworkConfig
    normalisation: dict[str, Any]
    training: dict[str, Any] = {}
    dataset: dict[str, Any] = {}
    metrics: dict[str, Any] = {}
    lineage: tuple[str, ...] = ()
    weights_sha256: str = ""

    @field_validator("network", mode="before")
    @classmethod
    def _paper_network_before_anchors(cls, value: Any) -> Any:
        """A config.json written before the anchored estimators has no `anchor`: its model is the paper's."""
        if isinstance(value, dict) and "anchor" not in value:
            return {**value, "anchor": "none"}
        return value

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return tuple(c.id for c in self.cameras)

    def airport_descriptor(self) -> Airport:
        return Airport.model_validate(self.airport.descriptor)


def airport_record(airport: Airport, runway: str) -> AirportRecord:
    airport.runway(runway)  # raises DescriptorError naming the available runways
    return AirportRecord(
        icao=airport.icao, runway=runway, sha256=descriptor_sha256(airport), descriptor=airport.model_dump(mode="json")
    )


def camera_record(camera: Camera) -> CameraRecord:
    return CameraRecord(
        id=camera.id, sha256=descriptor_sha256(camera), width_px=camera.intrinsics.width_px,
        height_px=camera.intrinsics.height_px,
    )


def _state_tensors(model: PositionModel) -> dict[str, torch.Tensor]:
    return {name: tensor.detach().contiguous().clone() for name, tensor in model.state_dict().items()}


def run_cameras(run_dir: Path | str) -> dict[str, Camera]:
    """The camera descriptors a run directory carries (empty for runs written before runs carried them)."""
    carried = Path(run_dir) / RUN_DESCRIPTORS_DIR
    return dict(Registry.from_root(carried).cameras) if (carried / "airports").is_dir() else {}


def write_run_descriptors(run_dir: Path, config: RunConfig, cameras: Iterable[Camera]) -> None:
    """RUN_DIR/descriptors/: the model's airport and those of `cameras` that are the model's own (same id and
    sha256); a camera file left from an earlier run in the same directory is removed."""
    recorded = {c.id: c.sha256 for c in config.cameras}
    own = [c for c in cameras if recorded.get(c.id) == descriptor_sha256(c)]
    files = tree_files([config.airport_descriptor()], sorted(own, key=lambda c: c.id))
    tree = run_dir / RUN_DESCRIPTORS_DIR
    for stale in sorted(tree.glob("*/**/*.yaml")):
        if stale.relative_to(tree).as_posix() not in files:
            stale.unlink()
    for relative, text in files.items():
        write_text_atomic(tree / relative, text)


def save_run(
    run_dir: Path | str, model: PositionModel, config: RunConfig, cameras: Iterable[Camera] = ()
) -> RunConfig:
    """Write the weights, then config.json (naming the weights' sha256) atomically, and the descriptors the run
    carries (`cameras`: descriptors of the model's cameras, where known); returns the config written."""
    run_dir = Path(run_dir)
    if config.camera_ids != model.camera_ids:
        raise ValueError(f"config cameras {config.camera_ids} differ from the model's {model.camera_ids}")
    blob = save_safetensors_bytes(_state_tensors(model), metadata={"towerkit_version": __version__})
    final = config.model_copy(
        update={"weights_sha256": hashlib.sha256(blob).hexdigest(), "normalisation": model.standardisation()}
    )
    write_bytes_atomic(run_dir / WEIGHTS_FILE, blob)
    write_json_atomic(run_dir / CONFIG_FILE, final.model_dump(mode="json"), sort_keys=False)
    write_run_descriptors(run_dir, final, cameras)
    return final


def read_config(run_dir: Path | str) -> RunConfig:
    """Parse and validate config.json (ModelMismatchError with the reason when it is not a towerkit run)."""
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise ModelMismatchError(f"{path}: missing; {run_dir} is not a towerkit run directory (train one first)")
    try:
        config = RunConfig.model_validate_json(path.read_text(encoding="utf-8"))
    except ValidationError as exc:
        raise ModelMismatchError(f"{path}: {first_validation_problem(exc)} ({exc.error_count()} problem(s))") from None
    if config.schema_version != SCHEMA_VERSION:
        raise ModelMismatchError(
            f"{path}: schema_version {config.schema_version} is not supported (this towerkit reads {SCHEMA_VERSION})"
        )
    if descriptor_sha256(config.airport_descriptor()) != config.airport.sha256:
        raise ModelMismatchError(f"{path}: airport descriptor does not match its recorded sha256 (file edited?)")
    return config


def build_model(config: RunConfig) -> PositionModel:
    """An untrained PositionModel with the shapes config.json describes."""
    shapes = [CameraShape(c.id, c.width_px, c.height_px, c.min_box_width_px) for c in config.cameras]
    return PositionModel(config.network, shapes)


def load_run(
    run_dir: Path | str, cameras: Iterable[Camera] | None = None, airport: Airport | None = None
) -> tuple[PositionModel, RunConfig]:
    """Load a run directory, verifying the weights against config.json and (when given) the cameras and airport
    it is about to be used with. Returns the model in eval mode and its config."""
    run_dir = Path(run_dir)
    config = read_config(run_dir)
    path = run_dir / WEIGHTS_FILE
    try:
        blob = path.read_bytes()
    except OSError as exc:
        raise ModelMismatchError(f"{path}: cannot read weights ({exc.strerror or exc})") from None
    digest = hashlib.sha256(blob).hexdigest()
    if digest != config.weights_sha256:
        raise ModelMismatchError(
            f"{path}: sha256 {digest[:12]}... differs from config.json's weights_sha256 {config.weights_sha256[:12]}... "
            "(these weights do not belong to this config.json)"
        )
    try:
        tensors = load_safetensors_bytes(blob)
    except SafetensorError as exc:
        raise ModelMismatchError(f"{path}: not a safetensors file ({exc})") from None
    model = build_model(config)
    check_state(model, tensors, path)
    model.load_state_dict(tensors, strict=True)
    check_normalisation(model, config, run_dir / CONFIG_FILE)
    if cameras is not None:
        check_cameras(config, cameras)
    if airport is not None:
        check_airport(config, airport)
    return model.eval(), config


def check_state(model: PositionModel, tensors: Mapping[str, torch.Tensor], path: Path) -> None:
    expected = {name: tuple(t.shape) for name, t in model.state_dict().items()}
    missing = sorted(set(expected) - set(tensors))
    extra = sorted(set(tensors) - set(expected))
    if missing or extra:
        raise ModelMismatchError(f"{path}: tensors missing {missing[:4]} / unexpected {extra[:4]} for config.json's cameras")
    for name, shape in expected.items():
        if tuple(tensors[name].shape) != shape:
            raise ModelMismatchError(f"{path}: {name} has shape {tuple(tensors[name].shape)}, config.json needs {shape}")


def check_normalisation(model: PositionModel, config: RunConfig, path: Path) -> None:
    if json.dumps(model.standardisation(), sort_keys=True) != json.dumps(config.normalisation, sort_keys=True):
        raise ModelMismatchError(f"{path}: normalisation constants differ from those inside the weights")


def check_cameras(config: RunConfig, cameras: Iterable[Camera] | Mapping[str, str]) -> None:
    """The cameras (descriptors, or id -> sha256) must be exactly the model's, descriptor for descriptor."""
    given = dict(cameras) if isinstance(cameras, Mapping) else {c.id: descriptor_sha256(c) for c in cameras}
    recorded = {c.id: c.sha256 for c in config.cameras}
    if set(given) != set(recorded):
        raise ModelMismatchError(
            f"model is for cameras {sorted(recorded)}, not {sorted(given)} "
            "(use `towerkit camera add` / `camera remove` to change a model's cameras)"
        )
    changed = sorted(camera_id for camera_id in recorded if given[camera_id] != recorded[camera_id])
    if changed:
        raise ModelMismatchError(
            f"camera descriptor(s) {changed} differ from the ones the model was trained with "
            f"(sha256 {given[changed[0]][:12]}... vs {recorded[changed[0]][:12]}...); retrain or re-add the camera"
        )


def check_airport(config: RunConfig, airport: Airport, runway: str | None = None) -> None:
    if airport.icao != config.airport.icao or (runway is not None and runway != config.airport.runway):
        asked = airport.icao if runway is None else f"{airport.icao} runway {runway}"
        raise ModelMismatchError(f"model is for {config.airport.icao} runway {config.airport.runway}, not {asked}")
    digest = descriptor_sha256(airport)
    if digest != config.airport.sha256:
        raise ModelMismatchError(
            f"airport {airport.icao} descriptor differs from the one the model was trained with "
            f"(sha256 {digest[:12]}... vs {config.airport.sha256[:12]}...); retrain for the new geometry"
        )
