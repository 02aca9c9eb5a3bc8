"""The training-side LSTM evaluation (towerkit.model.recurrence): the same outputs and gradients as nn.LSTM read at
each sample's last used step, from the same nn.LSTM weights; the estimator's flag leaves export and checkpoints alone."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from towerkit.model import CameraShape, CoordinateEstimator, NetworkConfig, PositionModel
from towerkit.model.recurrence import fast_recurrence, lstm_last_output, supports
from tests.test_anchored_model import _anchored_model, flown  # noqa: F401 (the anchored model and its fixture)


def _reference(lstm: nn.LSTM, sequence: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """nn.LSTM over the padded sequence, read at step clamp(length, 1) - 1 (CoordinateEstimator._last_hidden)."""
    outputs, _ = lstm(sequence)
    positions = torch.arange(sequence.shape[1], dtype=sequence.dtype)
    last = (positions.view(1, -1) == (lengths.clamp_min(1.0) - 1.0).unsqueeze(1)).to(sequence.dtype)
    return (outputs * last.unsqueeze(-1)).sum(dim=1)


@pytest.mark.parametrize("sizes", [(7, 16, 1, 4), (7, 16, 2, 3), (64, 256, 2, 3)])
@pytest.mark.parametrize("seed", [0, 1])
def test_outputs_and_gradients_match_nn_lstm(sizes, seed: int):
    n_input, hidden, layers, n_steps = sizes
    torch.manual_seed(seed)
    lstm = nn.LSTM(n_input, hidden, layers, batch_first=True)
    generator = torch.Generator().manual_seed(seed)
    batch = 97
    sequence = torch.randn(batch, n_steps, n_input, generator=generator)
    lengths = torch.randint(0, n_steps + 1, (batch,), generator=generator).to(torch.float32)  # 0 is read at step 0
    weights = torch.randn(batch, hidden, generator=generator)
    results = []
    for function in (_reference, lstm_last_output):
        lstm.zero_grad()
        inputs = sequence.clone().requires_grad_(True)
        out = function(lstm, inputs, lengths)
        (out * weights).sum().backward()
        results.append((out.detach(), inputs.grad, {k: p.grad.clone() for k, p in lstm.named_parameters()}))
    (ref_out, ref_in, ref_grads), (out, grad_in, grads) = results
    assert out.shape == (batch, hidden)
    torch.testing.assert_close(out, ref_out, rtol=0, atol=1e-5)
    torch.testing.assert_close(grad_in, ref_in, rtol=0, atol=1e-5)
    for key, value in ref_grads.items():
        torch.testing.assert_close(grads[key], value, rtol=0, atol=1e-5, msg=key)


def test_every_length_the_same_and_an_empty_batch():
    torch.manual_seed(2)
    lstm = nn.LSTM(5, 8, 2, batch_first=True)
    sequence = torch.randn(6, 3, 5)
    for length in (1.0, 2.0, 3.0):
        lengths = torch.full((6,), length)
        torch.testing.assert_close(lstm_last_output(lstm, sequence, lengths), _reference(lstm, sequence, lengths),
                                   rtol=0, atol=1e-6)
    assert lstm_last_output(lstm, sequence[:0], torch.zeros(0)).shape == (0, 8)


def test_unsupported_lstms_are_left_to_nn_lstm():
    assert supports(nn.LSTM(4, 4, 2, batch_first=True))
    assert not supports(nn.LSTM(4, 4, 2))  # time-first
    assert not supports(nn.LSTM(4, 4, 2, batch_first=True, bidirectional=True))
    assert not supports(nn.LSTM(4, 4, 2, batch_first=True, dropout=0.1))  # modules start in training mode


def _check_flag(estimator: CoordinateEstimator, features: torch.Tensor) -> None:
    generator = torch.Generator().manual_seed(3)
    used = torch.rand(features.shape[:2], generator=generator) < 0.6
    plain = estimator(features, used)
    assert estimator.fast_recurrence is False
    with fast_recurrence(estimator):
        assert estimator.fast_recurrence is True
        fast = estimator(features, used)
    assert estimator.fast_recurrence is False
    located = used.any(dim=1)
    torch.testing.assert_close(fast[located], plain[located], rtol=1e-5, atol=1e-5)
    # not a parameter or a buffer: checkpoints (and the export, which runs nn.LSTM) are unchanged
    assert not any("fast" in key for key in estimator.state_dict())


def test_estimator_flag_gives_the_same_estimate_and_is_restored():
    torch.manual_seed(0)
    estimator = CoordinateEstimator(NetworkConfig(calibration_hidden=(16,), feature_dim=12, lstm_hidden=24,
                                                  anchor="none"))
    _check_flag(estimator, torch.randn(40, 3, 12))


def test_estimator_flag_same_estimate_for_the_relative_default(registry, wsss, flown):
    model = _anchored_model(registry, wsss, flown, seed=1, anchor="relative")
    boxes, visible, _, _ = flown
    rows = visible.all(axis=1)
    b = torch.tensor(boxes[rows], dtype=torch.float32)
    with torch.no_grad():
        features = model.features(b, torch.ones(len(b), 2, dtype=torch.bool))
    _check_flag(model.estimator, features)


def test_model_state_dict_keys_unchanged_by_the_flag():
    torch.manual_seed(0)
    model = PositionModel(NetworkConfig(anchor="none", feature_dim=8, lstm_hidden=8, calibration_hidden=(8,)),
                          [CameraShape("a", 640, 480), CameraShape("b", 640, 480)])
    before = list(model.state_dict())
    with fast_recurrence(model.estimator):
        assert list(model.state_dict()) == before
