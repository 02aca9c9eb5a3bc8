"""The build side of bundles: a training run (torch) -> ONNX graphs checked against torch -> a bundle directory.

Why a package of its own: `towerkit.bundle` is the tower side (open, verify, run a bundle on onnxruntime) and must
install and import without torch; everything that needs the trained torch model to make a bundle lives here, after
`towerkit.train` in the package order (tests/test_layering.py). Needs the training extra (`pip install
'towerkit[train]'`).

Example::

    from towerkit.export import build_bundle

    result = build_bundle("runs/wsss", "WSSS-02L.tkb")       # export, parity check, write
    result.path, result.parity_estimate
"""

from __future__ import annotations

from towerkit.export.build import BuildResult, build_bundle, smoke_inputs

__all__ = ["BuildResult", "build_bundle", "smoke_inputs"]
