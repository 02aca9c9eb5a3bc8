"""Build a per-airport bundle from a training run: descriptors, ONNX models, detector spec and manifest (torch side:
`towerkit.bundle` reads and runs what this writes, without torch).

    RUN_DIR (model.safetensors + config.json)  --export + parity check-->  OUT (directory, or .zip)

The camera descriptors come from the descriptor tree (`airports/`, `cameras/`) and must be exactly the ones the
model was trained with (content sha256 recorded in config.json); the airport descriptor is the one config.json
carries. Before anything is written the exported graphs are run on onnxruntime against torch on the smoke batch
(the nominal approach as each camera sees it, with every single-camera subset); a gap above 1e-5 aborts the build.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from towerkit import __version__
from towerkit.bundle.manifest import (
    DETECTOR_FILE, ESTIMATOR_FILE, MANIFEST_FILE, AirportEntry, CameraEntry, FileEntry, Manifest, ModelEntry,
    AircraftShape, OutputSpec, SmokeCase, airport_file, calibration_file, camera_file, sha256_bytes,
)
from towerkit.descriptors import Airport, Camera, Registry, descriptor_sha256
from towerkit.detect.spec import DetectorSpec
from towerkit.errors import BundleError, ModelMismatchError
from towerkit.positioning import single_aircraft

#: Distances (NM to touchdown) of the smoke batch's nominal-approach boxes.
SMOKE_DISTANCES_NM = (1.0, 3.0, 5.0, 7.0, 9.5)
#: Box height / width of a B737-800 seen nearly head-on (fin to engine bottoms over wing span), for smoke boxes.
SMOKE_ASPECT = 0.36


@dataclass(frozen=True)
class BuildResult:
    path: Path
    manifest: Manifest
    parity_features: float
    parity_estimate: float


def descriptor_yaml(descriptor: Airport | Camera) -> bytes:
    """A descriptor as YAML (degrees, metres MSL) that loads back to the same content hash."""
    text = yaml.safe_dump(descriptor.model_dump(mode="json"), sort_keys=False, allow_unicode=True)
    return text.encode("utf-8")


def smoke_inputs(cameras: list[Camera], airport: Airport, runway: str) -> tuple[np.ndarray, np.ndarray]:
    """(B, N, 4) boxes and (B, N) detected: the nominal approach projected into each camera at SMOKE_DISTANCES_NM,
    once with every camera and once with each camera alone."""
    from towerkit.camera import CameraModel
    from towerkit.camera.coverage import approach_coverage
    from towerkit.geo import RunwayFrame

    frame = RunwayFrame.of(airport, runway)
    distances = np.asarray(SMOKE_DISTANCES_NM)
    columns = []
    for camera in cameras:
        rows = approach_coverage(CameraModel.from_descriptor(camera, airport), frame, distances, 34.32)
        width = np.array([max(r.width_px, 3.0) for r in rows])
        columns.append(np.column_stack([[r.x_px for r in rows], [r.y_px for r in rows], width, width * SMOKE_ASPECT]))
    boxes = np.stack(columns, axis=1).astype(np.float32)  # (D, N, 4)
    n = len(cameras)
    subsets = [np.ones(n, bool)] + ([np.eye(n, dtype=bool)[i] for i in range(n)] if n > 1 else [])
    all_boxes = np.concatenate([boxes] * len(subsets))
    all_detected = np.concatenate([np.tile(m, (len(distances), 1)) for m in subsets])
    return all_boxes, all_detected


def _camera_descriptors(registry: Registry, recorded: list[Any]) -> list[Camera]:
    cameras = []
    for record in recorded:
        camera = registry.camera(record.id)
        digest = descriptor_sha256(camera)
        if record.sha256 and digest != record.sha256:
            raise ModelMismatchError(
                f"{registry.path_of(record.id)}: camera {record.id!r} differs from the descriptor the model was "
                f"trained with (sha256 {digest[:12]}... vs {record.sha256[:12]}...); retrain or re-add the camera"
            )
        k = camera.intrinsics
        if (k.width_px, k.height_px) != (record.width_px, record.height_px):
            raise ModelMismatchError(
                f"camera {record.id!r} is {k.width_px}x{k.height_px} px but the model was trained on "
                f"{record.width_px}x{record.height_px}"
            )
        cameras.append(camera)
    return cameras


def _model_entry(path: str, model_bytes: bytes, session: Any) -> ModelEntry:
    from towerkit.bundle.sessions import check_no_external_data, opset_of, signature

    inputs, outputs = signature(session)
    return ModelEntry(path=path, opset=opset_of(check_no_external_data(model_bytes, path)), inputs=inputs, outputs=outputs)


def build_bundle(
    run_dir: Path | str,
    out: Path | str,
    detector: DetectorSpec | None = None,
    root: Path | str | None = None,
    as_zip: bool | None = None,
    overwrite: bool = False,
) -> BuildResult:
    """Export RUN_DIR's model and write the bundle `out` (zip when `as_zip`, or by default when out ends .zip)."""
    from towerkit.bundle.archive import write_bundle
    from towerkit.export.graphs import export_model, parity
    from towerkit.bundle.inference import OnnxPositioner
    from towerkit.train.checkpoint import load_run

    run_dir, out = Path(run_dir), Path(out)
    detector = detector or DetectorSpec()
    as_zip = out.suffix.lower() == ".zip" if as_zip is None else as_zip
    model, config = load_run(run_dir)
    registry = Registry.discover_for_run(root, run_dir)
    cameras = _camera_descriptors(registry, list(config.cameras))
    unknown = sorted(set(detector.camera_settings) - set(config.camera_ids))
    if unknown:
        raise BundleError(f"detector camera_settings name cameras {unknown} that the model lacks ({list(config.camera_ids)})")
    airport = config.airport_descriptor()
    runway = config.airport.runway

    exported = export_model(model)
    target = config.normalisation["target"]
    output = OutputSpec(names=config.network.target_names, mean_m=tuple(target["mean_m"]), std_m=tuple(target["std_m"]))
    from towerkit.sim.flight.fleet import known_sizes_m

    positioner = OnnxPositioner(config.camera_ids, exported.calibration, exported.estimator, output, threads=1,
                                min_box_width_px=[c.min_box_width_px for c in config.cameras],
                                trained_aircraft=single_aircraft(config.dataset.get("aircraft_type")),
                                aircraft_sizes_m=known_sizes_m())
    boxes, detected = smoke_inputs(cameras, airport, runway)
    gap = parity(model, positioner, boxes, detected)
    if not gap.ok:
        raise BundleError(
            f"exported ONNX models differ from torch by {max(gap.features, gap.estimate):.2e} on the smoke batch "
            "(allowed 1e-05); not writing a bundle"
        )
    from towerkit.export.graphs import torch_reference

    expected = torch_reference(model, boxes, detected)[1]

    from towerkit.bundle.assets import collect_assets

    detector, assets = collect_assets(detector)  # files the settings name travel inside the bundle
    files: dict[str, bytes] = {
        airport_file(airport.icao): descriptor_yaml(airport),
        ESTIMATOR_FILE: exported.estimator,
        DETECTOR_FILE: detector.to_json(),
        **assets,
    }
    sessions = positioner.sessions
    camera_entries = []
    for camera, record in zip(cameras, config.cameras, strict=True):
        files[camera_file(camera.id)] = descriptor_yaml(camera)
        files[calibration_file(camera.id)] = exported.calibration[camera.id]
        camera_entries.append(CameraEntry(
            id=camera.id, sha256=descriptor_sha256(camera), descriptor=camera_file(camera.id),
            width_px=camera.intrinsics.width_px, height_px=camera.intrinsics.height_px, fps=camera.fps,
            calibration=_model_entry(calibration_file(camera.id), exported.calibration[camera.id],
                                     sessions[f"calibration:{camera.id}"]),
            min_box_width_px=record.min_box_width_px, box_scale=record.box_scale,
        ))
    manifest = Manifest(
        towerkit_version=__version__,
        created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        airport=AirportEntry(icao=airport.icao, runway=runway, sha256=descriptor_sha256(airport),
                             descriptor=airport_file(airport.icao)),
        cameras=tuple(camera_entries),
        estimator=_model_entry(ESTIMATOR_FILE, exported.estimator, sessions["estimator"]),
        output=output,
        aircraft_shape=aircraft_shape(positioner.trained_aircraft, airport, runway),
        smoke=SmokeCase(
            boxes_px=tuple(tuple(tuple(float(v) for v in box) for box in row) for row in boxes),
            mask=tuple(tuple(bool(v) for v in row) for row in detected),
            expected_normalised=tuple(tuple(float(v) for v in row) for row in expected),
            expected_m=tuple(tuple(float(v) for v in row) for row in positioner.to_metres(expected)),
        ),
        training={"dataset": config.dataset, "config": config.training, "network": config.network.model_dump(mode="json"),
                  "lineage": list(config.lineage),
                  # the type input's table (towerkit.positioning.Positioner.size_scale): the tower needs no OpenAP
                  "aircraft": {"trained": positioner.trained_aircraft, "sizes_m": {k: list(v) for k, v in positioner.aircraft_sizes_m.items()}}},
        metrics=_metrics(config.metrics, run_dir),
        source={"run_dir": str(run_dir.resolve()), "weights_sha256": config.weights_sha256,
                "run_towerkit_version": config.towerkit_version},
        files=tuple(FileEntry(path=p, sha256=sha256_bytes(b), size_bytes=len(b)) for p, b in sorted(files.items())),
    )
    files[MANIFEST_FILE] = manifest.to_json()
    path = write_bundle(files, out, as_zip, overwrite)
    return BuildResult(path, manifest, gap.features, gap.estimate)


def aircraft_shape(code: str | None, airport: Any, runway: str) -> AircraftShape | None:
    """The trained type's hull points and approach pitch for the runtime's box EKF (None without one type)."""
    if code is None:
        return None
    from towerkit.geo import RunwayFrame
    from towerkit.sim.flight.aircraft import aircraft_type

    aircraft = aircraft_type(code)
    pitch = aircraft.angle_of_attack_deg - RunwayFrame.of(airport, runway).runway.ils.glide_slope_deg
    points = tuple(tuple(float(v) for v in p) for p in aircraft.box_points_body())
    return AircraftShape(type=code, points_body_m=points, pitch_deg=pitch)  # type: ignore[arg-type]


def _metrics(metrics: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    """Test metrics from config.json, plus an evaluation report's summary when RUN_DIR holds one."""
    import json

    out = {k: v for k, v in metrics.items() if k != "phases"}
    for name in ("evaluation.json", "report.json", "metrics.json"):
        path = run_dir / name
        if path.is_file():
            try:
                out[name.removesuffix(".json")] = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError):
                continue
    return out
