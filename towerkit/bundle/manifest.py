"""manifest.json of a deployment bundle: what the bundle holds, for which airport and cameras, and how to check it.

The manifest is the one source of truth a tower site trusts: every other file of the bundle is listed with its
sha256 and size, each camera with the sha256 of its descriptor, each ONNX model with its input/output signature,
and a smoke-inference case (inputs and the output the exporting torch model gave) that `towerkit bundle verify`
replays. The schema version is checked before anything else, so a bundle from a newer towerkit fails with that
reason rather than with a field error.
"""

from __future__ import annotations

import hashlib
import json
import re
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from towerkit.errors import BundleError, first_validation_problem
from towerkit.positioning.box_scale import NO_SCALE, BoxScale

SCHEMA_VERSION = 1
BUNDLE_FORMAT = "towerkit-bundle"
MANIFEST_FILE = "manifest.json"
DETECTOR_FILE = "detector.json"
ESTIMATOR_FILE = "models/estimator.onnx"

_SHA256 = re.compile(r"^[0-9a-f]{64}$")
Sha256 = Annotated[str, Field(pattern=_SHA256.pattern)]


def sha256_bytes(data: bytes) -> str:
    """Hex sha256 of `data`."""
    return hashlib.sha256(data).hexdigest()


def calibration_file(camera_id: str) -> str:
    """Bundle path of one camera's calibration network."""
    return f"models/calibration-{camera_id}.onnx"


def camera_file(camera_id: str) -> str:
    return f"cameras/{camera_id}.yaml"


def airport_file(icao: str) -> str:
    return f"airport/{icao}.yaml"


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class FileEntry(_Frozen):
    """One file of the bundle (path relative to the bundle root, POSIX separators)."""

    path: str
    sha256: Sha256
    size_bytes: Annotated[int, Field(ge=0)]

    @field_validator("path")
    @classmethod
    def _safe(cls, value: str) -> str:
        problem = unsafe_path_reason(value)
        if problem:
            raise ValueError(problem)
        return value


class TensorSpec(_Frozen):
    """One input or output of an ONNX graph: name, element type (numpy name) and shape (ints or axis names)."""

    name: str
    dtype: str
    shape: tuple[int | str, ...]


class ModelEntry(_Frozen):
    """An ONNX model of the bundle and the signature it must have."""

    path: str
    opset: Annotated[int, Field(ge=17)]
    inputs: tuple[TensorSpec, ...]
    outputs: tuple[TensorSpec, ...]


class AirportEntry(_Frozen):
    icao: str
    runway: str
    sha256: Sha256
    descriptor: str


class CameraEntry(_Frozen):
    """One camera slot (slots are in sorted id order, as the estimator expects them)."""

    id: str
    sha256: Sha256
    descriptor: str
    width_px: Annotated[int, Field(gt=0)]
    height_px: Annotated[int, Field(gt=0)]
    fps: Annotated[float, Field(gt=0)]
    calibration: ModelEntry
    #: Usable range (towerkit.camera.usable): the view is left out below this box width when another camera saw
    #: the aircraft (chosen by add-camera); 0 = always used.
    min_box_width_px: Annotated[float, Field(ge=0)] = 0.0
    #: Box-scale correction (width, height factors) applied to this camera's boxes before the models
    #: (towerkit.positioning.box_scale, from the run's config.json); (1, 1) = none.
    box_scale: BoxScale = NO_SCALE


class AircraftShape(_Frozen):
    """The trained type's shape for the box EKF's measurement model (`towerkit run --temporal box-ekf`): the body
    points whose projections bound its box (m, body axes x forward, y right, z down: the simulator's mesh hull)
    and the pitch on the approach (angle of attack less the glide slope)."""

    type: str
    points_body_m: Annotated[tuple[tuple[float, float, float], ...], Field(min_length=4)]
    pitch_deg: Annotated[float, Field(ge=-15.0, le=20.0)]


class OutputSpec(_Frozen):
    """How the estimator's normalised output becomes runway-frame metres: value_m = output * std_m + mean_m."""

    frame: Literal["runway"] = "runway"
    names: tuple[str, ...]
    mean_m: tuple[float, ...]
    std_m: tuple[float, ...]

    @model_validator(mode="after")
    def _lengths(self) -> "OutputSpec":
        if not (len(self.names) == len(self.mean_m) == len(self.std_m)) or self.names[:2] != ("along_m", "cross_m"):
            raise ValueError(f"output names/mean_m/std_m must be parallel and start along_m, cross_m (got {self.names})")
        return self

    @property
    def with_height(self) -> bool:
        return "up_m" in self.names


class SmokeCase(_Frozen):
    """A fixed input batch and the output the torch model gave for it (metres, runway frame)."""

    boxes_px: tuple[tuple[tuple[float, float, float, float], ...], ...]
    mask: tuple[tuple[bool, ...], ...]
    expected_normalised: tuple[tuple[float, ...], ...]
    expected_m: tuple[tuple[float, ...], ...]
    atol_normalised: Annotated[float, Field(gt=0)] = 1e-5
    #: The same outputs in metres must match `expected_m` this closely: the check that catches an edited
    #: `output.mean_m` / `std_m` (the normalised output does not change when the scaling does).
    atol_m: Annotated[float, Field(gt=0, le=10.0)] = 0.1


class Manifest(_Frozen):
    """Everything manifest.json holds (docs/RUNTIME.md describes each field)."""

    format: Literal["towerkit-bundle"] = BUNDLE_FORMAT
    schema_version: Literal[1] = SCHEMA_VERSION
    towerkit_version: str
    created_utc: str
    airport: AirportEntry
    cameras: Annotated[tuple[CameraEntry, ...], Field(min_length=1)]
    estimator: ModelEntry
    output: OutputSpec
    detector: str = DETECTOR_FILE
    smoke: SmokeCase
    #: Absent in bundles of a mixed fleet (no one shape) or built before it existed: no box EKF then.
    aircraft_shape: AircraftShape | None = None
    training: dict[str, Any] = {}
    metrics: dict[str, Any] = {}
    source: dict[str, Any] = {}
    files: tuple[FileEntry, ...]

    @model_validator(mode="after")
    def _consistent(self) -> "Manifest":
        ids = [c.id for c in self.cameras]
        if ids != sorted(ids) or len(set(ids)) != len(ids):
            raise ValueError(f"cameras must be unique and sorted by id (got {ids})")
        listed = [f.path for f in self.files]
        if len(set(listed)) != len(listed):
            raise ValueError("files lists a path twice")
        referenced = [self.airport.descriptor, self.estimator.path, self.detector]
        for camera in self.cameras:
            referenced += [camera.descriptor, camera.calibration.path]
        missing = sorted(set(referenced) - set(listed))
        if missing:
            raise ValueError(f"files does not list {missing}")
        n = len(self.cameras)
        smoke = self.smoke
        if any(len(row) != n for row in smoke.boxes_px) or any(len(row) != n for row in smoke.mask):
            raise ValueError(f"smoke inputs must have one slot per camera ({n})")
        if not (len(smoke.boxes_px) == len(smoke.mask) == len(smoke.expected_m) == len(smoke.expected_normalised)):
            raise ValueError("smoke boxes_px, mask and expected outputs must have the same batch size")
        return self

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return tuple(c.id for c in self.cameras)

    def file(self, path: str) -> FileEntry:
        for entry in self.files:
            if entry.path == path:
                return entry
        raise BundleError(f"{MANIFEST_FILE}: no file entry for {path!r}")

    def to_json(self) -> bytes:
        return (json.dumps(self.model_dump(mode="json"), indent=2) + "\n").encode("utf-8")


def unsafe_path_reason(path: str) -> str | None:
    """Why `path` may not name a file inside a bundle (absolute, drive, backslash, '..', empty part), or None."""
    if not path or path.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", path):
        return f"path {path!r} is absolute; bundle paths are relative to the bundle root"
    if "\\" in path:
        return f"path {path!r} contains a backslash; bundle paths use '/'"
    parts = path.split("/")
    if any(part == ".." for part in parts):
        return f"path {path!r} leaves the bundle ('..')"
    if any(part in ("", ".") for part in parts):
        return f"path {path!r} has an empty or '.' component"
    if "\x00" in path:
        return f"path {path!r} contains a NUL byte"
    return None


def parse_manifest(data: bytes, where: str = MANIFEST_FILE) -> Manifest:
    """Validate manifest.json bytes: format and schema version first, then every field (BundleError, one line)."""
    try:
        raw = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BundleError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(raw, dict):
        raise BundleError(f"{where}: expected a JSON object (got {type(raw).__name__})")
    if raw.get("format") != BUNDLE_FORMAT:
        raise BundleError(f"{where}: format is {raw.get('format')!r}, not {BUNDLE_FORMAT!r}; is this a towerkit bundle?")
    version = raw.get("schema_version")
    if version != SCHEMA_VERSION:
        raise BundleError(
            f"{where}: unknown schema_version {version!r}; this towerkit reads schema {SCHEMA_VERSION} "
            "(rebuild the bundle with this towerkit, or upgrade towerkit)"
        )
    try:
        return Manifest.model_validate(raw)
    except ValidationError as exc:
        raise BundleError(f"{where}: {first_validation_problem(exc)} ({exc.error_count()} problem(s))") from None
