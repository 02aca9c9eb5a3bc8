"""Per-airport deployment bundles: ONNX models, descriptors, detector choice and a checksummed manifest.

This is the tower side: opening, verifying and running a bundle (`open_bundle`, `verify_bundle`, the
`OnnxPositioner`) needs only onnxruntime, and nothing here imports torch (tests/test_layering.py). Building one from
a training run (`towerkit.export.build_bundle`, `towerkit bundle build`) is the torch side, in `towerkit.export`.

Example::

    from towerkit.bundle import open_bundle, verify_bundle

    report = verify_bundle("WSSS-02L.tkb")
    assert report.ok, report.first_failure
    bundle = open_bundle("WSSS-02L.tkb")
    positions = bundle.positioner().predict_batch(boxes_px, detected)  # (B, N, 4), (B, N) bool
    positions.runway_m, positions.used                                  # (B, 2|3) runway metres, (B, N)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["Bundle", "DetectorSpec", "Manifest", "OnnxPositioner", "open_bundle", "verify_bundle"]

_WHERE = {
    "Bundle": "towerkit.bundle.load", "open_bundle": "towerkit.bundle.load",
    "DetectorSpec": "towerkit.detect.spec", "Manifest": "towerkit.bundle.manifest",
    "OnnxPositioner": "towerkit.bundle.inference", "verify_bundle": "towerkit.bundle.verify",
}

if TYPE_CHECKING:
    from towerkit.bundle.inference import OnnxPositioner
    from towerkit.bundle.load import Bundle, open_bundle
    from towerkit.bundle.manifest import Manifest
    from towerkit.bundle.verify import verify_bundle
    from towerkit.detect.spec import DetectorSpec


def __getattr__(name: str) -> Any:
    """Import on first use, so `import towerkit.bundle` stays cheap (onnxruntime loads with the first bundle)."""
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'towerkit.bundle' has no attribute {name!r}")
