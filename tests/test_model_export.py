"""The export design holds: one graph per CalibrationNet (pixel boxes in) and one CoordinateEstimator graph with a
dynamic camera axis and a mask, both matching torch under onnxruntime."""

from __future__ import annotations

import io
import warnings

import numpy as np
import onnxruntime as ort
import torch

from towerkit.model import CameraShape, NetworkConfig, PositionModel

SMALL = NetworkConfig(calibration_hidden=(16, 16), feature_dim=24, lstm_hidden=20)


def _export(module: torch.nn.Module, args: tuple, names: list[str], dynamic: dict) -> ort.InferenceSession:
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, args, buffer, input_names=names, output_names=["out"], dynamic_axes=dynamic,
                          dynamo=False, opset_version=17)
    return ort.InferenceSession(buffer.getvalue(), providers=["CPUExecutionProvider"])


def test_estimator_graph_serves_any_camera_count_with_a_mask():
    torch.manual_seed(0)
    model = PositionModel(SMALL, [CameraShape(c, 1920, 1080) for c in ("a", "b", "c")]).eval()
    features = torch.randn(4, 3, SMALL.feature_dim)
    mask = torch.tensor([[1, 1, 1], [1, 0, 1], [0, 0, 1], [1, 1, 0]]).bool()
    session = _export(model.estimator, (features, mask), ["features", "mask"],
                      {"features": {0: "batch", 1: "cameras"}, "mask": {0: "batch", 1: "cameras"}, "out": {0: "batch"}})
    generator = torch.Generator().manual_seed(1)
    for n_cameras in (1, 2, 3, 4):
        f = torch.randn(9, n_cameras, SMALL.feature_dim, generator=generator)
        m = torch.rand(9, n_cameras, generator=generator) > 0.4
        m[:, -1] = True
        got = session.run(None, {"features": f.numpy(), "mask": m.numpy()})[0]
        with torch.no_grad():
            expected = model.estimator(f, m).numpy()
        np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-5)


def test_calibration_graph_takes_raw_pixel_boxes():
    torch.manual_seed(0)
    model = PositionModel(SMALL, [CameraShape("a", 1920, 1080)]).eval()
    net = model.calibration["a"]
    net.set_standardisation(torch.tensor([0.1, -0.2, -5.0, -5.5]), torch.tensor([0.2, 0.1, 0.6, 0.5]))
    boxes = torch.tensor([[1000.0, 520.0, 9.0, 3.0], [20.0, 1070.0, 150.0, 60.0]])
    session = _export(net, (boxes,), ["boxes_px"], {"boxes_px": {0: "batch"}, "out": {0: "batch"}})
    got = session.run(None, {"boxes_px": boxes.numpy()})[0]
    with torch.no_grad():
        np.testing.assert_allclose(got, net(boxes).numpy(), rtol=1e-4, atol=1e-5)
