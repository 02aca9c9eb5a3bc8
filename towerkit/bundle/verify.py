"""`towerkit bundle verify`: is this bundle intact and will it run here? No torch.

Checks, in order (a failed step stops the ones that depend on it): the container and its paths, the manifest
schema, every file's sha256 and size, the descriptors' content hashes and the detector spec (all in
`open_bundle`); each ONNX model loads on onnxruntime without external data and has the signature the manifest
records; the smoke batch gives the stored expected output, normalised and in metres (`expected_m`, within
`atol_m`: an edited `output.mean_m` or swapped calibration models fail here); the files detector settings name
are the bundle's own (`towerkit.bundle.assets`: a path outside the bundle fails); the detector backend is installed,
builds with each camera's settings and returns valid Detections on one blank frame.

`towerkit run` performs the same model checks before its first frame (`require_trusted`): a bundle verify would
refuse never runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from towerkit.bundle.load import Bundle, open_bundle
from towerkit.errors import BundleError, DetectorError


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    detail: str


@dataclass(frozen=True)
class VerifyReport:
    location: Path
    checks: tuple[Check, ...]
    bundle: Bundle | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def first_failure(self) -> Check | None:
        return next((c for c in self.checks if not c.ok), None)


def verify_bundle(location: Path | str, threads: int = 1) -> VerifyReport:
    """Run every check on the bundle at `location`; never raises for a bad bundle (see `VerifyReport.ok`)."""
    location = Path(location)
    checks: list[Check] = []
    try:
        bundle = open_bundle(location)
    except BundleError as exc:
        return VerifyReport(location, (Check("files, checksums and schemas", False, str(exc)),))
    manifest = bundle.manifest
    checks.append(Check("files, checksums and schemas", True,
                        f"{len(manifest.files)} files match {manifest.format} schema {manifest.schema_version}"))
    try:
        positioner = bundle.positioner(threads)
    except BundleError as exc:
        checks.append(Check("models load", False, str(exc)))
        return VerifyReport(location, tuple(checks), bundle)
    checks.append(Check("models load", True, f"{len(positioner.sessions)} ONNX graphs on onnxruntime, no external data"))
    checks.append(_signatures(bundle, positioner))
    checks.append(_smoke(bundle, positioner))
    checks.append(_assets(bundle))
    checks.append(_detector(bundle))
    if checks[-1].ok:
        checks.append(_detector_runs(bundle))
    return VerifyReport(location, tuple(checks), bundle)


def require_trusted(bundle: Bundle, threads: int = 1) -> None:
    """The model checks of `verify_bundle` on an opened bundle (`open_bundle` did the file checks): models
    load, signatures, smoke inference normalised and in metres. BundleError naming the first failure."""
    try:
        positioner = bundle.positioner(threads)
    except BundleError as exc:
        raise BundleError(f"{bundle.location}: models load: {exc}") from None
    for check in (_signatures(bundle, positioner), _smoke(bundle, positioner)):
        if not check.ok:
            raise BundleError(f"{bundle.location}: {check.name}: {check.detail} (`towerkit bundle verify` refuses "
                              "this bundle; it is not run)")


def _signatures(bundle: Bundle, positioner) -> Check:
    from towerkit.bundle.sessions import signature

    expected = {f"calibration:{c.id}": c.calibration for c in bundle.manifest.cameras}
    expected["estimator"] = bundle.manifest.estimator
    for role, session in positioner.sessions.items():
        inputs, outputs = signature(session)
        entry = expected[role]
        if (inputs, outputs) != (entry.inputs, entry.outputs):
            return Check("model signatures", False,
                         f"{entry.path}: inputs/outputs {[(s.name, s.shape) for s in inputs + outputs]} differ from "
                         f"the manifest's {[(s.name, s.shape) for s in entry.inputs + entry.outputs]}")
    return Check("model signatures", True, "inputs and outputs as recorded")


def _smoke(bundle: Bundle, positioner) -> Check:
    smoke = bundle.manifest.smoke
    boxes = np.asarray(smoke.boxes_px, dtype=np.float32)
    detected = np.asarray(smoke.mask, dtype=bool)  # the detections; each camera's usable range applies
    got = positioner.estimate_normalised(boxes, positioner.usable(boxes, detected))
    expected = np.asarray(smoke.expected_normalised)
    gap = float(np.max(np.abs(got - expected)))
    with np.errstate(over="ignore", invalid="ignore"):
        metres = float(np.max(np.abs(positioner.to_metres(got) - np.asarray(smoke.expected_m))))
    if not gap <= smoke.atol_normalised:  # NaN fails too
        return Check("smoke inference", False,
                     f"output differs from the stored expected output by {gap:.2e} (allowed {smoke.atol_normalised:.0e}); "
                     f"{metres:.3f} m at most")
    if not metres <= smoke.atol_m:
        return Check("smoke inference", False,
                     f"positions differ from the stored expected_m by {metres:.6g} m (allowed {smoke.atol_m:g} m): "
                     "output.mean_m / std_m do not match the model")
    return Check("smoke inference", True, f"{len(boxes)} frame-sets within {gap:.1e} of torch ({metres:.4f} m, "
                                          f"allowed {smoke.atol_m:g} m)")


def _assets(bundle: Bundle) -> Check:
    """Settings that name files use the bundle's own copies (checked against their sha256 by `open_bundle`)."""
    from towerkit.bundle.assets import outside_files

    outside = outside_files(bundle.detector)
    if outside:
        return Check("detector assets", False, f"setting {outside[0]}: rebuild the bundle (`bundle build` copies "
                                               "the files settings name into it)")
    assets = bundle.detector.assets
    if not assets:
        return Check("detector assets", True, "no setting names a file")
    return Check("detector assets", True, f"{len(assets)} setting(s) use files inside the bundle "
                                          f"({', '.join(sorted({a.path for a in assets}))}), sha256 as recorded")


def _detector(bundle: Bundle) -> Check:
    from towerkit.detect.registry import default_registry

    name = bundle.detector.backend
    try:
        entry = default_registry().entry(name)
    except DetectorError as exc:
        return Check("detector backend", False, str(exc))
    if entry.status == "error":
        return Check("detector backend", False, f"detector {name!r} cannot be used: {entry.error}")
    return Check("detector backend", True, f"{name} ({entry.distribution} {entry.version}), mode {bundle.detector.mode}")


def _detector_runs(bundle: Bundle) -> Check:
    """Build the bundle's backend with each camera's settings and run it on one blank frame of that camera."""
    from towerkit.detect.detections import Detections
    from towerkit.detect.registry import create_detector

    spec = bundle.detector
    for camera in bundle.cameras:
        try:
            backend = create_detector(spec.backend, **spec.settings_for(camera.id))
            size = getattr(getattr(backend, "info", None), "input_size_px", None)
            width, height = size if size else (camera.intrinsics.width_px, camera.intrinsics.height_px)
            found = backend(np.zeros((height, width, 3), np.uint8))
        except Exception as exc:  # noqa: BLE001 - any failure of the backend is the finding
            return Check("detector runs", False, f"camera {camera.id}: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}")
        if not isinstance(found, Detections):
            return Check("detector runs", False, f"camera {camera.id}: backend returned {type(found).__name__}, not Detections")
    return Check("detector runs", True, f"built for {len(bundle.cameras)} camera(s), one blank frame each")
