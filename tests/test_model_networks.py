"""Networks: shapes for 1-4 cameras, absent cameras skipped (not zero-filled), normalisation inside the graph."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.model import (
    AuxHead,
    CalibrationNet,
    CameraShape,
    CoordinateEstimator,
    NetworkConfig,
    PositionModel,
    TargetScaler,
    box_features_np,
    compact_used,
    with_cameras,
)

SMALL = NetworkConfig(calibration_hidden=(16, 16), feature_dim=24, lstm_hidden=20, lstm_layers=2, anchor="none")


def _model(n_cameras: int, config: NetworkConfig = SMALL, seed: int = 0) -> PositionModel:
    torch.manual_seed(seed)
    cameras = [CameraShape(f"cam-{chr(ord('d') - i)}", 1920, 1080) for i in range(n_cameras)]
    return PositionModel(config, cameras)


def _boxes(batch: int, n_cameras: int, seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    centre = torch.rand(batch, n_cameras, 2, generator=generator) * torch.tensor([1920.0, 1080.0])
    size = 3.0 + torch.rand(batch, n_cameras, 2, generator=generator) * 40.0
    return torch.cat([centre, size], dim=-1)


def test_paper_sizes_and_output_shapes():
    config = NetworkConfig(anchor="none")  # the paper's network
    calibration = CalibrationNet(config, 1920, 1080)
    linear_sizes = [(m.in_features, m.out_features) for m in calibration.mlp if isinstance(m, torch.nn.Linear)]
    assert linear_sizes == [(4, 128), (128, 128), (128, 256)]
    aux = AuxHead(config)
    assert [(m.in_features, m.out_features) for m in aux.mlp if isinstance(m, torch.nn.Linear)] == [
        (256, 128), (128, 128), (128, 2)
    ]
    estimator = CoordinateEstimator(NetworkConfig(with_height=True, anchor="none"))
    assert (estimator.lstm.input_size, estimator.lstm.hidden_size, estimator.lstm.num_layers) == (256, 256, 2)
    assert estimator.lstm.batch_first and estimator.head.out_features == 3


@pytest.mark.parametrize("n_cameras", [1, 2, 3, 4])
@pytest.mark.parametrize("with_height", [False, True])
def test_forward_shapes_for_any_camera_count(n_cameras: int, with_height: bool):
    config = SMALL.model_copy(update={"with_height": with_height})
    model = _model(n_cameras, config)
    boxes = _boxes(7, n_cameras)
    mask = torch.ones(7, n_cameras, dtype=torch.bool)
    out = model(boxes, mask)
    outputs = 3 if with_height else 2
    assert out.features.shape == (7, n_cameras, config.feature_dim)
    assert out.aux.shape == (7, n_cameras, outputs)
    assert out.estimate.shape == (7, outputs)
    assert model.estimate_m(boxes, mask).dtype == torch.float64


def test_camera_slots_are_sorted_ids():
    model = _model(3)
    assert model.camera_ids == ("cam-b", "cam-c", "cam-d")
    assert all(k.startswith(("calibration.cam-", "aux.cam-", "estimator.", "target_scaler.")) for k in model.state_dict())


def test_absent_cameras_are_skipped_not_zero_filled():
    """The estimate equals the LSTM run on the present cameras alone, whatever sits in the absent slots."""
    model = _model(4).eval()
    boxes = _boxes(6, 4)
    mask = torch.tensor([[1, 1, 1, 1], [1, 0, 1, 0], [0, 0, 0, 1], [0, 1, 1, 0], [1, 0, 0, 0], [0, 1, 0, 1]]).bool()
    garbage = boxes.clone()
    garbage[~mask] = float("nan")
    with torch.no_grad():
        estimate = model(garbage, mask).estimate
        features = model.features(boxes, mask)
        for row in range(len(mask)):
            present = mask[row].nonzero().flatten()
            outputs, _ = model.estimator.lstm(features[row : row + 1, present])
            reference = model.estimator.head(outputs[:, -1])
            torch.testing.assert_close(estimate[row : row + 1], reference, rtol=1e-5, atol=1e-6)
        zero_filled = model.estimator(torch.where(mask.unsqueeze(-1), features, 0.0), torch.ones_like(mask))
    assert torch.isfinite(estimate).all()
    assert not torch.allclose(zero_filled[1], estimate[1])  # zero-filling would have changed the answer


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.booleans(), min_size=4, max_size=4), min_size=1, max_size=8))
def test_compact_used_keeps_order_and_counts(rows: list[list[bool]]):
    mask = torch.tensor(rows)
    features = torch.arange(len(rows) * 4 * 2, dtype=torch.float32).reshape(len(rows), 4, 2)
    compacted, lengths = compact_used(features, mask)
    for i, row in enumerate(rows):
        present = [j for j, m in enumerate(row) if m]
        assert lengths[i] == len(present)
        torch.testing.assert_close(compacted[i, : len(present)], features[i, present])
        assert (compacted[i, len(present) :] == 0).all()


def test_calibration_normalisation_matches_numpy_and_lives_in_the_module():
    net = CalibrationNet(SMALL, 1920, 1080)
    boxes = np.array([[959.5, 539.5, 9.0, 3.0], [0.0, 1079.0, 120.0, 40.0]])
    fixed = box_features_np(boxes, 1920, 1080)
    np.testing.assert_allclose(fixed[0], [0.0, 0.0, np.log(9 / 1920), np.log(3 / 1080)], atol=1e-12)
    mean, std = fixed.mean(axis=0), fixed.std(axis=0) + 0.5
    net.set_standardisation(torch.tensor(mean), torch.tensor(std))
    got = net.box_features(torch.tensor(boxes, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(got, (fixed - mean) / std, rtol=1e-5, atol=1e-5)
    assert {"image_size_px", "feature_mean", "feature_std"} <= set(net.state_dict())


def test_input_arrays_are_not_mutated():
    model = _model(2)
    boxes, mask = _boxes(3, 2), torch.tensor([[1, 0], [0, 1], [1, 1]]).bool()
    boxes[0, 1] = float("nan")
    before_boxes, before_mask = boxes.clone(), mask.clone()
    model(boxes, mask)
    assert torch.equal(mask, before_mask) and torch.allclose(boxes, before_boxes, equal_nan=True)


def test_target_scaler_round_trip_keeps_metres():
    scaler = TargetScaler(2)
    scaler.set([-9000.0, 3.0], [5300.0, 5300.0])
    metres = torch.tensor([[-18402.123, 41.5], [-300.25, -2.0]], dtype=torch.float64)
    back = scaler.to_metres(scaler.normalise(metres))
    assert torch.allclose(back, metres, atol=2e-3)


def test_with_cameras_copies_kept_tensors_and_initialises_new_ones():
    model = _model(2)
    bigger = with_cameras(model, [*model.cameras, CameraShape("cam-a", 640, 480)])
    assert bigger.camera_ids == ("cam-a", "cam-c", "cam-d")
    old, new = model.state_dict(), bigger.state_dict()
    for name, tensor in old.items():
        assert torch.equal(new[name], tensor), name
    assert bigger.calibration["cam-a"].image_size_px.tolist() == [640.0, 480.0]
    smaller = with_cameras(model, [model.cameras[0]])
    assert smaller.camera_ids == ("cam-c",) and not any("cam-d" in k for k in smaller.state_dict())


def test_rejects_bad_camera_sets():
    with pytest.raises(ValueError, match="at least one camera"):
        PositionModel(SMALL, [])
    with pytest.raises(ValueError, match="unique"):
        PositionModel(SMALL, [CameraShape("a", 10, 10), CameraShape("a", 10, 10)])
    with pytest.raises(ValueError, match="letters, digits"):
        PositionModel(SMALL, [CameraShape("cam.1", 10, 10)])
