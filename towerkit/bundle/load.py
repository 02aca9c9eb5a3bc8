"""Open a bundle safely: container checks, schema, every checksum, descriptors, detector spec. No torch.

`open_bundle` refuses (BundleError, one line naming the file) a container with unsafe entries, an unknown schema
version, a file whose bytes differ from the manifest, a file the manifest does not list, a descriptor whose
content hash is not the one recorded, or an ONNX model with tensors stored as external data (checked again when
sessions are made by `Bundle.positioner`).

Example::

    from towerkit.bundle import open_bundle

    bundle = open_bundle("WSSS-02L.tkb")
    positioner = bundle.positioner(threads=1)
    positions = positioner.predict_batch(boxes_px, detected)  # (B, N, 4), (B, N) -> RunwayPositions
    positions.runway_m                                         # (B, 2|3) runway-frame metres
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel

from towerkit.bundle.archive import BundleFiles, read_bundle_files
from towerkit.bundle.detector import parse_detector_spec
from towerkit.positioning import single_aircraft
from towerkit.bundle.inference import OnnxPositioner
from towerkit.bundle.manifest import MANIFEST_FILE, Manifest, parse_manifest, sha256_bytes
from towerkit.descriptors import Airport, Camera, descriptor_sha256
from towerkit.detect.spec import DetectorSpec
from towerkit.errors import BundleError, DescriptorError

M = TypeVar("M", bound=BaseModel)


@dataclass(frozen=True)
class Bundle:
    """A checked bundle: its manifest, descriptors (cameras in slot order), detector spec and file bytes."""

    location: Path
    manifest: Manifest
    airport: Airport
    cameras: tuple[Camera, ...]
    detector: DetectorSpec
    files: BundleFiles = field(repr=False)

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return self.manifest.camera_ids

    @property
    def runway(self) -> str:
        return self.manifest.airport.runway

    def camera(self, camera_id: str) -> Camera:
        for camera in self.cameras:
            if camera.id == camera_id:
                return camera
        raise BundleError(f"{self.location}: bundle has no camera {camera_id!r} (cameras: {', '.join(self.camera_ids)})")

    def runway_frame(self):  # -> towerkit.geo.RunwayFrame (pyproj; imported on use)
        from towerkit.geo import RunwayFrame

        return RunwayFrame.of(self.airport, self.runway)

    def model_bytes(self) -> tuple[dict[str, bytes], bytes]:
        """(calibration ONNX bytes by camera id, estimator ONNX bytes)."""
        calibration = {c.id: self.files.read(c.calibration.path) for c in self.manifest.cameras}
        return calibration, self.files.read(self.manifest.estimator.path)

    def positioner(self, threads: int = 1) -> OnnxPositioner:
        """onnxruntime sessions of the bundle's models (`threads` intra-op threads each, no spinning)."""
        calibration, estimator = self.model_bytes()
        aircraft = self.manifest.training.get("aircraft") or {}
        return OnnxPositioner(self.camera_ids, calibration, estimator, self.manifest.output, threads,
                              [c.min_box_width_px for c in self.manifest.cameras],
                              single_aircraft(aircraft.get("trained")), aircraft.get("sizes_m"),
                              [c.box_scale for c in self.manifest.cameras])


def check_checksums(files: BundleFiles, manifest: Manifest) -> None:
    """Every listed file present with its size and sha256; no file the manifest does not list."""
    listed = {entry.path for entry in manifest.files}
    unlisted = sorted(set(files.files) - listed - {MANIFEST_FILE})
    if unlisted:
        raise BundleError(f"{files.location}: file {unlisted[0]!r} is not listed in {MANIFEST_FILE} (added after the build?)")
    for entry in manifest.files:
        data = files.read(entry.path)
        digest = sha256_bytes(data)
        if len(data) != entry.size_bytes or digest != entry.sha256:
            raise BundleError(
                f"{files.location}: file {entry.path!r} was altered (sha256 {digest[:12]}..., {len(data)} bytes; "
                f"{MANIFEST_FILE} records {entry.sha256[:12]}..., {entry.size_bytes} bytes)"
            )


def parse_descriptor(data: bytes, model: type[M], where: str) -> M:
    """A descriptor from YAML bytes, parsed and validated exactly as a descriptor file is (safe tags, no
    duplicate keys, size cap, strict types); BundleError naming the file and field."""
    from towerkit.descriptors.loading import parse_yaml, validate_parsed

    try:
        parsed, root = parse_yaml(data.decode("utf-8"), where)
        return validate_parsed(parsed, root, model, where)
    except UnicodeDecodeError:
        raise BundleError(f"{where}: not UTF-8 text") from None
    except DescriptorError as exc:
        raise BundleError(str(exc).splitlines()[0]) from None


def open_bundle(location: Path | str) -> Bundle:
    """Read and check the bundle at `location` (directory or zip). Raises BundleError on any problem."""
    files = read_bundle_files(location)
    where = f"{files.location}/{MANIFEST_FILE}" if files.kind == "directory" else f"{files.location}:{MANIFEST_FILE}"
    if MANIFEST_FILE not in files.files:
        raise BundleError(f"{files.location}: no {MANIFEST_FILE}; not a towerkit bundle")
    manifest = parse_manifest(files.files[MANIFEST_FILE], where)
    check_checksums(files, manifest)
    airport = parse_descriptor(files.read(manifest.airport.descriptor), Airport, manifest.airport.descriptor)
    if descriptor_sha256(airport) != manifest.airport.sha256 or airport.icao != manifest.airport.icao:
        raise BundleError(f"{manifest.airport.descriptor}: descriptor content does not match the manifest's airport entry")
    airport.runway(manifest.airport.runway)
    cameras = []
    for entry in manifest.cameras:
        camera = parse_descriptor(files.read(entry.descriptor), Camera, entry.descriptor)
        k = camera.intrinsics
        if (camera.id, descriptor_sha256(camera), k.width_px, k.height_px) != (entry.id, entry.sha256, entry.width_px, entry.height_px):
            raise BundleError(f"{entry.descriptor}: descriptor content does not match the manifest's camera {entry.id!r}")
        cameras.append(camera)
    from towerkit.bundle.assets import resolve_assets

    detector = resolve_assets(parse_detector_spec(files.read(manifest.detector), manifest.detector), files)
    from towerkit.bundle.sessions import check_no_external_data

    for entry in (*(c.calibration for c in manifest.cameras), manifest.estimator):
        check_no_external_data(files.read(entry.path), entry.path)
    return Bundle(files.location, manifest, airport, tuple(cameras), detector, files)
