"""Virtual-camera augmentation: one extra view per chosen sample, order of the real cameras kept."""

from __future__ import annotations

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.model import CameraShape, NetworkConfig, PositionModel
from towerkit.train.augment import BoxJitter, add_virtual_camera, insert_slot

SMALL = NetworkConfig(calibration_hidden=(8,), feature_dim=6, lstm_hidden=5, anchor="none")


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 4), st.data())
def test_insert_slot_keeps_order_and_adds_one(n_slots: int, data):
    batch = data.draw(st.integers(1, 5))
    detected = torch.tensor(data.draw(st.lists(st.lists(st.booleans(), min_size=n_slots, max_size=n_slots), min_size=batch, max_size=batch)))
    position = torch.tensor(data.draw(st.lists(st.integers(0, n_slots), min_size=batch, max_size=batch)))
    active = torch.tensor(data.draw(st.lists(st.booleans(), min_size=batch, max_size=batch)))
    features = torch.arange(batch * n_slots, dtype=torch.float32).reshape(batch, n_slots, 1)
    extra = torch.full((batch, 1), -1.0)
    out, out_used = insert_slot(features, detected, extra, active, position)
    assert out.shape == (batch, n_slots + 1, 1)
    for b in range(batch):
        k = int(position[b])
        assert out[b, k, 0] == -1.0 and bool(out_used[b, k]) == bool(active[b])
        rest = [s for s in range(n_slots + 1) if s != k]
        assert torch.equal(out[b, rest, 0], features[b, :, 0])
        assert torch.equal(out_used[b, rest], detected[b])


def test_virtual_camera_is_a_jittered_view_through_the_source_calibration():
    torch.manual_seed(0)
    model = PositionModel(SMALL, [CameraShape("a", 1920, 1080), CameraShape("b", 1920, 1080)])
    boxes = torch.tensor([[[900.0, 500.0, 20.0, 7.0], [800.0, 450.0, 16.0, 6.0]]]).repeat(64, 1, 1)
    detected = torch.ones(64, 2, dtype=torch.bool)
    detected[::2, 1] = False
    with torch.no_grad():
        features = model.features(boxes, detected)
        out, out_used = add_virtual_camera(model, boxes, features, detected, 1.0, BoxJitter(0.0, 0.0, 0.0),
                                           torch.Generator().manual_seed(0))
    assert out.shape == (64, 3, SMALL.feature_dim)
    assert torch.equal(out_used.sum(dim=1), detected.sum(dim=1) + 1)
    # zero jitter: the virtual view equals one of the sample's own present camera features
    for b in range(64):
        own = [features[b, i] for i in range(2) if detected[b, i]]
        present = out[b, out_used[b]]
        matches = sum(int(any(torch.allclose(v, o) for o in own)) for v in present)
        assert matches == len(present)
    none, none_used = add_virtual_camera(model, boxes, features, detected, 0.0, BoxJitter(), torch.Generator())
    assert torch.equal(none_used.sum(dim=1), detected.sum(dim=1))


def test_jitter_follows_the_noise_model():
    jitter = BoxJitter(centre_sigma_px=0.5, size_sigma_px=0.5, size_sigma_frac=0.03)
    boxes = torch.tensor([[1000.0, 500.0, 100.0, 30.0]]).repeat(20000, 1)
    moved = jitter.apply(boxes, torch.Generator().manual_seed(0)) - boxes
    std = moved.std(dim=0)
    assert torch.allclose(std, torch.tensor([0.5, 0.5, 3.5, 1.4]), rtol=0.05)
    manifest = {"noise_model": {"config": {"centre_sigma_px": 1.0, "size_sigma_px": 0.25, "size_sigma_frac": 0.1}}}
    assert BoxJitter.from_manifest(manifest) == BoxJitter(1.0, 0.25, 0.1)
    assert BoxJitter.from_manifest({}) == BoxJitter()
