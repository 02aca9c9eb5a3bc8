"""The training loop's shortcuts (issue 15 item 4) compute what the plain paths compute: estimator-only and aux-only
prediction, precomputed frozen features, the virtual camera through only the samples that get one, fused Adam, and
the per-epoch validation subset."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from pydantic import ValidationError

from tests.test_model_networks import SMALL, _boxes, _model
from towerkit.train.augment import BoxJitter, add_virtual_camera, insert_slot
from towerkit.train.config import AddCameraConfig, TrainConfig
from towerkit.train.loop import adam
from towerkit.train.tensors import (
    TensorSet, epoch_subset, predict, predict_aux, predict_estimate, predict_features,
)


def _inputs(batch: int = 300, n_cameras: int = 3, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    detected = torch.rand(batch, n_cameras, generator=generator) < 0.7
    return _boxes(batch, n_cameras, seed), detected


def test_estimate_and_aux_alone_equal_the_full_prediction():
    model = _model(3)
    boxes, detected = _inputs()
    estimate, aux = predict(model, boxes, detected, batch_size=64)
    torch.testing.assert_close(predict_aux(model, boxes, detected, batch_size=64), aux)
    torch.testing.assert_close(predict_estimate(model, boxes, detected, batch_size=64), estimate)
    features = predict_features(model, boxes, detected, batch_size=128)
    torch.testing.assert_close(features, model.features(boxes, detected).detach())
    torch.testing.assert_close(predict_estimate(model, boxes, detected, 64, features=features), estimate)
    model.set_min_box_width(model.camera_ids[0], 20.0)  # the usable range is applied with precomputed features too
    estimate, _ = predict(model, boxes, detected, batch_size=64)
    torch.testing.assert_close(predict_estimate(model, boxes, detected, 64, features=features), estimate)


def _virtual_camera_reference(model, boxes, features, used, probability, jitter, generator):
    """The augmentation as it was before issue 15: every sample through every source camera's net."""
    batch, n_slots = used.shape
    active = (torch.rand(batch, generator=generator) < probability) & used.any(dim=1)
    scores = torch.rand(batch, n_slots, generator=generator).masked_fill(~used, -1.0)
    source = scores.argmax(dim=1)
    jittered = jitter.apply(boxes[torch.arange(batch), source], generator)
    extra = torch.zeros(batch, features.shape[-1], dtype=features.dtype)
    for i, camera_id in enumerate(model.camera_ids):
        chosen = source == i
        if bool(chosen.any()):
            extra = torch.where(chosen.unsqueeze(-1), model.calibration[camera_id](jittered), extra)
    position = torch.floor(torch.rand(batch, generator=generator) * (n_slots + 1)).long().clamp_max(n_slots)
    return insert_slot(features, used, extra, active, position)


def test_virtual_camera_through_the_chosen_samples_only_is_unchanged():
    model = _model(2)
    boxes, detected = _inputs(n_cameras=2, seed=4)
    with torch.no_grad():
        features = model.features(boxes, detected)
        new = add_virtual_camera(model, boxes, features, detected, 0.3, BoxJitter(), torch.Generator().manual_seed(9))
        old = _virtual_camera_reference(model, boxes, features, detected, 0.3, BoxJitter(),
                                        torch.Generator().manual_seed(9))
    assert torch.equal(new[1], old[1])
    used = new[1].unsqueeze(-1)
    torch.testing.assert_close(torch.where(used, new[0], 0.0), torch.where(used, old[0], 0.0))


def test_fused_adam_makes_the_plain_update():
    torch.manual_seed(0)
    a = torch.nn.LSTM(4, 8, 2, batch_first=True)
    b = torch.nn.LSTM(4, 8, 2, batch_first=True)
    b.load_state_dict(a.state_dict())
    fused, plain = adam(list(a.parameters()), 1e-2), torch.optim.Adam(b.parameters(), lr=1e-2)
    assert fused.defaults.get("fused") is True
    x = torch.randn(16, 3, 4)
    for _ in range(5):
        for net, optimiser in ((a, fused), (b, plain)):
            optimiser.zero_grad()
            net(x)[0].square().mean().backward()
            optimiser.step()
    for p, q in zip(a.parameters(), b.parameters()):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)


def test_epoch_validation_subset():
    class Frames:  # the TensorSet's frame-sets: only take() is used by subset_rows
        def take(self, index):
            return index

    boxes, detected = _inputs(batch=1000, n_cameras=2)
    data = TensorSet(Frames(), boxes, detected, torch.zeros(1000, SMALL.n_outputs))
    assert epoch_subset(data, None) is data and epoch_subset(data, 600) is data  # fewer than 2x: all of it
    every_fourth = epoch_subset(data, 250)
    assert len(every_fourth) == 250 and np.array_equal(every_fourth.frames, np.arange(0, 1000, 4))
    assert torch.equal(every_fourth.boxes, boxes[::4])


def test_epoch_validation_setting_validates():
    assert TrainConfig().epoch_val_frames == 4096 and AddCameraConfig().epoch_val_frames == 4096
    assert TrainConfig(epoch_val_frames=None).epoch_val_frames is None
    for bad in (0, -5):
        with pytest.raises(ValidationError):
            TrainConfig(epoch_val_frames=bad)
