"""Virtual-camera augmentation: teach the estimator that a sequence may hold more cameras than it was trained with.

With only two cameras in the data, the LSTM never sees a third vector, so a camera added later (add-camera, frozen
estimator) lands on an untrained step and makes the estimate worse. A virtual camera fixes that cheaply: for a
sample, one detected camera's box is re-jittered with the detector noise model, passed through that camera's own
calibration net, and the feature is inserted at a random position of the sequence. The LSTM thereby learns to fuse
1..N+1 consistent views in any order, which is what add-camera relies on. Only the estimator's input changes; the
boxes of real cameras are untouched.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from towerkit.model import PositionModel


@dataclass(frozen=True)
class BoxJitter:
    """Detector noise of docs/CONVENTIONS.md section 6 (defaults) applied once more to a detected box."""

    centre_sigma_px: float = 0.5
    size_sigma_px: float = 0.5
    size_sigma_frac: float = 0.03

    @classmethod
    def from_manifest(cls, manifest: dict) -> "BoxJitter":
        """The dataset's own noise model when its manifest states one (towerkit.sim writes it), else the defaults."""
        noise = manifest.get("noise_model")
        config = noise.get("config", {}) if isinstance(noise, dict) else {}
        fields = {k: float(config[k]) for k in ("centre_sigma_px", "size_sigma_px", "size_sigma_frac") if k in config}
        return cls(**fields)

    def apply(self, boxes_px: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """(..., 4) boxes -> jittered copy (sizes kept >= 1 px)."""
        noise = torch.randn(boxes_px.shape, generator=generator, dtype=boxes_px.dtype)
        centre = boxes_px[..., :2] + noise[..., :2] * self.centre_sigma_px
        sigma = self.size_sigma_px + self.size_sigma_frac * boxes_px[..., 2:]
        size = (boxes_px[..., 2:] + noise[..., 2:] * sigma).clamp_min(1.0)
        return torch.cat([centre, size], dim=-1)


def insert_slot(
    features: torch.Tensor, used: torch.Tensor, extra: torch.Tensor, active: torch.Tensor, position: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Insert `extra` (B, F) before slot `position` (B,) in 0..N: (B, N, F), (B, N) -> (B, N + 1, F), (B, N + 1).

    `active` (B,) says whether the inserted slot counts as used; the order of the other slots is kept."""
    n_slots = features.shape[1]
    out_features, out_mask = [], []
    for slot in range(n_slots + 1):
        before = (slot < position).unsqueeze(-1)
        at = (slot == position).unsqueeze(-1)
        previous = features[:, min(slot, n_slots - 1)]
        shifted = features[:, max(slot - 1, 0)]
        out_features.append(torch.where(before, previous, torch.where(at, extra, shifted)))
        m_prev, m_shift = used[:, min(slot, n_slots - 1)], used[:, max(slot - 1, 0)]
        out_mask.append(torch.where(before[:, 0], m_prev, torch.where(at[:, 0], active, m_shift)))
    return torch.stack(out_features, dim=1), torch.stack(out_mask, dim=1)


def add_virtual_camera(
    model: PositionModel,
    boxes_px: torch.Tensor,
    features: torch.Tensor,
    used: torch.Tensor,
    probability: float,
    jitter: BoxJitter,
    generator: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """With `probability` per sample (that has a camera), add one virtual view of a detected camera (docstring above).

    boxes (B, N, 4), features (B, N, F), used (B, N) -> features (B, N + 1, F), used (B, N + 1). The virtual feature
    carries gradients into the source camera's calibration net when the caller's features do."""
    batch, n_slots = used.shape
    active = (torch.rand(batch, generator=generator) < probability) & used.any(dim=1)
    scores = torch.rand(batch, n_slots, generator=generator).masked_fill(~used, -1.0)
    source = scores.argmax(dim=1)
    jittered = jitter.apply(boxes_px[torch.arange(batch), source], generator)
    extra = torch.zeros(batch, features.shape[-1], dtype=features.dtype)
    # Only the samples that get a virtual view go through their source camera's net (an inactive slot is unused
    # and its content never read).
    for i, camera_id in enumerate(model.camera_ids):
        rows = torch.nonzero(active & (source == i)).squeeze(1)
        if len(rows):
            extra = extra.index_put((rows,), model.calibration[camera_id](jittered.index_select(0, rows)))
    position = torch.floor(torch.rand(batch, generator=generator) * (n_slots + 1)).long().clamp_max(n_slots)
    return insert_slot(features, used, extra, active, position)
