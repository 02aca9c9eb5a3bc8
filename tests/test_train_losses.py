"""Eq. 1, the estimator loss and camera dropout."""

from __future__ import annotations

import pytest
import torch

from towerkit.train.losses import calibration_loss, drop_one_camera, elementwise_loss, estimator_loss


def test_eq1_is_truth_plus_consistency_and_detaches_the_other_camera():
    aux = torch.tensor([[[0.0, 1.0], [2.0, 1.0]], [[1.0, 1.0], [5.0, 5.0]]], requires_grad=True)
    target = torch.tensor([[1.0, 1.0], [1.0, 1.0]])
    detected = torch.tensor([[True, True], [True, False]])
    total, truth, consistency = calibration_loss(aux, target, detected, "mse", 1.0, cameras=[0])
    # camera 0: truth over both samples ((1 + 0) / 2 per element -> mean over 2 outputs), pair only in sample 0
    expected_truth = (elementwise_loss(aux[0, 0], target[0], "mse", 1) + elementwise_loss(aux[1, 0], target[1], "mse", 1)) / 2
    expected_pair = elementwise_loss(aux[0, 0], aux[0, 1], "mse", 1)
    torch.testing.assert_close(truth, expected_truth)
    torch.testing.assert_close(consistency, expected_pair)
    torch.testing.assert_close(total, truth + consistency)
    total.backward()
    assert aux.grad is not None
    assert torch.all(aux.grad[:, 1] == 0)  # Loss_0 never moves camera 1 (its aux output is the detached target)
    assert torch.any(aux.grad[:, 0] != 0)


def test_consistency_weight_and_missing_pairs():
    aux = torch.randn(5, 3, 2)
    target = torch.randn(5, 2)
    only_one = torch.zeros(5, 3, dtype=torch.bool)
    only_one[:, 1] = True
    total, truth, consistency = calibration_loss(aux, target, only_one, "huber", 0.1, consistency_weight=3.0)
    assert consistency == 0 and torch.isfinite(total)
    full = torch.ones(5, 3, dtype=torch.bool)
    t1, _, c1 = calibration_loss(aux, target, full, "l1", 0.1, consistency_weight=1.0)
    t3, _, c3 = calibration_loss(aux, target, full, "l1", 0.1, consistency_weight=3.0)
    torch.testing.assert_close(t3 - t1, 2.0 * c1)


def test_huber_is_quadratic_inside_and_linear_outside():
    pred = torch.tensor([[0.05, 2.0]])
    zero = torch.zeros(1, 2)
    loss = elementwise_loss(pred, zero, "huber", 0.1)
    torch.testing.assert_close(loss, torch.tensor([(0.5 * 0.05**2 / 0.1 + (2.0 - 0.05)) / 2]))


def test_estimator_loss_ignores_samples_without_cameras():
    estimate = torch.tensor([[1.0, 0.0], [100.0, 100.0]])
    target = torch.zeros(2, 2)
    detected = torch.tensor([[True, False], [False, False]])
    torch.testing.assert_close(estimator_loss(estimate, target, detected, "mse", 1.0), torch.tensor(0.5))


@pytest.mark.parametrize("per_batch", [False, True])
def test_camera_dropout_removes_at_most_one_and_never_the_last(per_batch: bool):
    generator = torch.Generator().manual_seed(0)
    detected = torch.rand(4000, 3, generator=torch.Generator().manual_seed(1)) < 0.7
    original = detected.clone()
    for _ in range(5 if per_batch else 1):
        dropped = drop_one_camera(detected, 0.5, generator, per_batch=per_batch)
        assert not (dropped & ~detected).any()  # never adds a camera
        removed = (detected & ~dropped).sum(dim=1)
        assert removed.max() <= 1
        assert (dropped.sum(dim=1) >= torch.clamp(detected.sum(dim=1), max=1)).all()  # the only camera is kept
        assert torch.equal(detected, original)  # the input is left alone
    several = detected.sum(dim=1) >= 2
    fraction = float((detected & ~drop_one_camera(detected, 0.5, generator)).any(dim=1)[several].float().mean())
    assert 0.45 < fraction < 0.55  # per-sample rate is the requested probability


def test_camera_dropout_is_seeded():
    detected = torch.ones(64, 2, dtype=torch.bool)
    a = drop_one_camera(detected, 0.5, torch.Generator().manual_seed(3))
    b = drop_one_camera(detected, 0.5, torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    assert torch.equal(drop_one_camera(detected, 0.0, torch.Generator()), detected)
