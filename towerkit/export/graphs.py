"""ONNX export of a trained PositionModel: one graph per camera's CalibrationNet, one estimator graph for any N.

Only `towerkit.model`, `towerkit.train` and this package (`towerkit.export`) import torch; everything that runs a
bundle (`towerkit.bundle`, `towerkit.runtime`) uses onnxruntime alone. Graphs (opset 17, float32, all weights inside the file):

    calibration-<camera>.onnx   boxes_px (batch, 4) pixel boxes        -> features (batch, F)
    estimator.onnx              features (batch, cameras, F), mask (batch, cameras) bool -> estimate (batch, O)

`batch` and `cameras` are dynamic axes, so one estimator graph serves 1..N cameras and any subset of them. The
estimator's output is in the normalised target space; the manifest carries the mean/std that turn it into metres.
Torch 2.13 without onnxscript only offers the TorchScript exporter (`dynamo=False`); the model's estimator was
written for it (no packed sequences), so no wrapper is needed beyond fixing names and axes.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass

import numpy as np
import torch

from towerkit.model import PositionModel
from towerkit.model.networks import CalibrationNet, CoordinateEstimator, feature_width

OPSET = 17
#: The largest |onnxruntime - torch| allowed on the normalised estimator output and on features.
PARITY_ATOL = 1e-5


@dataclass(frozen=True)
class ExportedModels:
    """ONNX bytes of one PositionModel: calibration graphs by camera id (slot order) and the estimator graph."""

    calibration: dict[str, bytes]
    estimator: bytes


def _export(module: torch.nn.Module, args: tuple[torch.Tensor, ...], input_names: list[str], output_names: list[str],
            dynamic_axes: dict[str, dict[int, str]], opset: int) -> bytes:
    buffer = io.BytesIO()
    module = module.eval()
    with torch.no_grad(), warnings.catch_warnings():
        # the legacy exporter's deprecation notice, and tracer notes about the LSTM's batch-first checks
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module, args, buffer, input_names=input_names, output_names=output_names, dynamic_axes=dynamic_axes,
            opset_version=opset, do_constant_folding=True, export_params=True, dynamo=False,
        )
    return buffer.getvalue()


def export_calibration(net: CalibrationNet, opset: int = OPSET) -> bytes:
    """One camera's CalibrationNet (normalisation inside): boxes_px (batch, 4) -> features (batch, F)."""
    width, height = (float(v) for v in net.image_size_px)
    example = torch.tensor([[width / 2, height / 2, 12.0, 4.0], [width / 3, height / 3, 30.0, 9.0]])
    return _export(net, (example,), ["boxes_px"], ["features"], {"boxes_px": {0: "batch"}, "features": {0: "batch"}}, opset)


def export_estimator(estimator: CoordinateEstimator, feature_dim: int, opset: int = OPSET) -> bytes:
    """The CoordinateEstimator with dynamic batch and camera axes: features, mask -> estimate (normalised)."""
    generator = torch.Generator().manual_seed(0)
    features = torch.randn(2, 3, feature_dim, generator=generator)
    mask = torch.tensor([[True, False, True], [True, True, True]])
    axes = {"features": {0: "batch", 1: "cameras"}, "mask": {0: "batch", 1: "cameras"}, "estimate": {0: "batch"}}
    return _export(estimator, (features, mask), ["features", "mask"], ["estimate"], axes, opset)


def export_model(model: PositionModel, opset: int = OPSET) -> ExportedModels:
    """Every graph of `model` (eval mode is set on the graphs exported; the caller's model is not changed)."""
    was_training = model.training
    try:
        model.eval()
        calibration = {camera_id: export_calibration(model.calibration[camera_id], opset) for camera_id in model.camera_ids}
        estimator = export_estimator(model.estimator, feature_width(model.config), opset)
    finally:
        model.train(was_training)
    return ExportedModels(calibration, estimator)


def torch_reference(model: PositionModel, boxes_px: np.ndarray, detected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What torch gives for (B, N, 4) boxes and (B, N) detected, over the used views only (each camera's usable
    range, towerkit.camera.usable, exactly as the ONNX positioner applies it): (B, N, F) features (zeros where a
    view is not used) and (B, O) normalised estimates, both float64 numpy."""
    with torch.no_grad():
        boxes = torch.as_tensor(np.asarray(boxes_px, dtype=np.float32))
        used = model.usable(boxes, torch.as_tensor(np.asarray(detected, dtype=bool)))
        features = model.features(boxes, used)
        estimate = model.estimator(features, used)
        features = torch.where(used.unsqueeze(-1), features, torch.zeros_like(features))
    return features.double().numpy(), estimate.double().numpy()


@dataclass(frozen=True)
class Parity:
    """Largest absolute onnxruntime - torch differences over one batch."""

    features: float
    estimate: float

    @property
    def ok(self) -> bool:
        return self.features <= PARITY_ATOL and self.estimate <= PARITY_ATOL


def parity(model: PositionModel, positioner: "object", boxes_px: np.ndarray, detected: np.ndarray) -> Parity:
    """Compare a torch PositionModel with an OnnxPositioner built from its export on one input batch (both on the
    views each camera's usable range leaves)."""
    features, estimate = torch_reference(model, boxes_px, detected)
    used = positioner.usable(np.asarray(boxes_px, np.float32), np.asarray(detected, bool))  # type: ignore[attr-defined]
    onnx_features = positioner.features(boxes_px, used)  # type: ignore[attr-defined]
    onnx_estimate = positioner.estimate_normalised(boxes_px, used)  # type: ignore[attr-defined]
    rows = used.any(axis=1)
    estimate_gap = float(np.max(np.abs(onnx_estimate[rows] - estimate[rows]), initial=0.0))
    return Parity(features=float(np.max(np.abs(onnx_features - features), initial=0.0)), estimate=estimate_gap)
