"""`towerkit bundle verify`: is this bundle intact and will it run here? No torch.

Checks, in order (a failed step stops the ones that depend on it): the container and its paths, the manifest
schema, every file's sha256 and size, the descriptors' content hashes and the detector spec (all in
`open_bundle`); each ONNX model loads on onnxruntime without external data and has the signature the manifest
records; the smoke batch gives the stored expected output; the detector backend is installed.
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
    checks.append(_detector(bundle))
    return VerifyReport(location, tuple(checks), bundle)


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
    metres = float(np.max(np.abs(positioner.to_metres(got) - np.asarray(smoke.expected_m))))
    if not gap <= smoke.atol_normalised:  # NaN fails too
        return Check("smoke inference", False,
                     f"output differs from the stored expected output by {gap:.2e} (allowed {smoke.atol_normalised:.0e}); "
                     f"{metres:.3f} m at most")
    return Check("smoke inference", True, f"{len(boxes)} frame-sets within {gap:.1e} of torch ({metres:.4f} m)")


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
