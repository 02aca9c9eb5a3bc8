"""The paper's three networks (section IV.B-C): CalibrationNet, AuxHead and CoordinateEstimator.

Shapes: B = batch, N = camera slots (the model's cameras in sorted id order), F = feature_dim, O = outputs.

Export design: one graph per camera for CalibrationNet (raw pixel box in, feature out, normalisation inside) and one
CoordinateEstimator graph taking (B, N, F) features plus a (B, N) `used` mask with a dynamic N. Adding a camera then adds
one small graph and leaves every other graph byte-identical, and one estimator graph serves any camera count. The
estimator uses only matmul / cumsum / compare ops and a plain LSTM, all of which ONNX exports directly.
"""

from __future__ import annotations

import torch
from torch import nn

from towerkit.model.config import NetworkConfig
from towerkit.model.geometry import GEOMETRIC_DIMS, CameraPose, GeometricFront, fuse_views, fused_spread
from towerkit.model.normalize import MIN_SIDE_PX
from towerkit.model.recurrence import lstm_last_output, supports

#: Width of the per-view description the "relative" anchored estimator feeds its LSTM.
RELATIVE_DIM = 64

_ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "silu": nn.SiLU, "gelu": nn.GELU, "tanh": nn.Tanh}


def feature_width(config: NetworkConfig) -> int:
    """Numbers per camera feature vector: F, plus the geometry of an anchored model."""
    return config.feature_dim + (GEOMETRIC_DIMS if config.anchored else 0)


def mlp(sizes: list[int], activation: str) -> nn.Sequential:
    """Linear layers through `sizes` with the activation between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2:
            layers.append(_ACTIVATIONS[activation]())
    return nn.Sequential(*layers)


class CalibrationNet(nn.Module):
    """One camera's box (x, y, w, h) in pixels -> a camera-independent feature vector.

    The fixed box map of `towerkit.model.normalize` and the per-camera standardisation are buffers inside the
    module, so callers (and the exported graph) feed raw full-frame pixel boxes. (B, 4) -> (B, F).

    An anchored model (`config.anchored`) appends GEOMETRIC_DIMS numbers to the MLP's F: the box's geometry from the
    camera's descriptor (`towerkit.model.geometry.GeometricFront`), so its features are (B, F + GEOMETRIC_DIMS).
    """

    def __init__(self, config: NetworkConfig, width_px: int, height_px: int, pose: CameraPose | None = None) -> None:
        super().__init__()
        self.mlp = mlp([4, *config.calibration_hidden, config.feature_dim], config.activation)
        self.geometry = GeometricFront(pose) if config.anchored else None
        self.register_buffer("image_size_px", torch.tensor([float(width_px), float(height_px)]))
        self.register_buffer("feature_mean", torch.zeros(4))
        self.register_buffer("feature_std", torch.ones(4))

    def set_standardisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Install the training-set mean/std of the fixed box features (4 values each)."""
        self.feature_mean.copy_(torch.as_tensor(mean, dtype=self.feature_mean.dtype))
        self.feature_std.copy_(torch.as_tensor(std, dtype=self.feature_std.dtype))

    def box_features(self, boxes_px: torch.Tensor) -> torch.Tensor:
        """(B, 4) pixel boxes -> (B, 4) standardised features (normalize.py documents the map)."""
        size = self.image_size_px
        centre = (boxes_px[:, :2] - (size - 1.0) / 2.0) / (size / 2.0)
        log_size = torch.log(boxes_px[:, 2:].clamp_min(MIN_SIDE_PX) / size)
        return (torch.cat([centre, log_size], dim=1) - self.feature_mean) / self.feature_std

    def learned(self, boxes_px: torch.Tensor) -> torch.Tensor:
        """(B, 4) pixel boxes -> (B, F): the MLP's features alone (an anchored model's first F of `forward`)."""
        return self.mlp(self.box_features(boxes_px))

    def forward(self, boxes_px: torch.Tensor) -> torch.Tensor:
        learned = self.learned(boxes_px)
        if self.geometry is None:
            return learned
        return torch.cat([learned, self.geometry(boxes_px)], dim=1)


class AuxHead(nn.Module):
    """The reversed calibration network: feature (B, F) -> normalised runway-frame target (B, O)."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        sizes = [config.feature_dim, *reversed(config.calibration_hidden), config.n_outputs]
        self.mlp = mlp(sizes, config.activation)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.mlp(features)


def compact_used(features: torch.Tensor, used: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Move each sample's used camera vectors to the front, keeping their (sorted id) order.

    features (B, N, F), used (B, N) bool -> compacted (B, N, F) (zeros after the used ones) and lengths (B,).
    Done with a 0/1 permutation matmul rather than a gather or a packed sequence so that it exports to ONNX as-is.
    """
    weight = used.to(features.dtype)
    n_slots = features.shape[1]
    slot = torch.cumsum(weight, dim=1) - 1.0  # target position of each used camera
    positions = torch.arange(n_slots, device=features.device, dtype=features.dtype)
    permutation = (slot.unsqueeze(1) == positions.view(1, -1, 1)).to(features.dtype) * weight.unsqueeze(1)
    # where() rather than multiply: an unused slot may hold non-finite garbage and 0 * inf is NaN.
    clean = torch.where(used.unsqueeze(-1), features, torch.zeros_like(features))
    return torch.matmul(permutation, clean), weight.sum(dim=1)


class CoordinateEstimator(nn.Module):
    """LSTM over the used cameras' features (sorted camera id order), last hidden state -> Linear -> outputs.

    Unused cameras are skipped, not zero-filled: the used vectors are compacted to the front and the output is
    read at step length - 1, so (the LSTM being causal) the padding after the last used camera has no effect and
    the result equals running the LSTM on the used cameras alone. (B, N, F), (B, N) bool -> (B, O). A sample
    with no camera at all gets the prediction of an empty sequence read at step 0; callers must not use it.
    (The exported graph names the second input `mask`, the bundle format's name for it.)
    """

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.anchored = config.anchored
        self.fused_scale = config.correction_scale == "fused"
        self.n_outputs = config.n_outputs
        # "relative": each view is described only by its disagreement with the fused point (3, and along its own
        # ray in its own sigmas, 1), its two spreads (range and size, 2) and the box aspect (1), through a small
        # per-view MLP; nothing that says where the aircraft is.
        self.relative = mlp([7, RELATIVE_DIM, RELATIVE_DIM], config.activation) if config.anchor == "relative" else None
        lstm_input = RELATIVE_DIM if self.relative is not None else feature_width(config)
        self.lstm = nn.LSTM(lstm_input, config.lstm_hidden, config.lstm_layers, batch_first=True)
        head_input = config.lstm_hidden + (3 if config.anchor == "geometric" else 0)
        self.head = nn.Linear(head_input, config.n_outputs)
        #: Set by the trainer (towerkit.model.recurrence.fast_recurrence): the LSTM's output at each sample's last
        #: used step computed without the padded steps (same weights, same numbers to float rounding). Not a
        #: parameter or buffer: the checkpoint and the exported graph (nn.LSTM) are unchanged.
        self.fast_recurrence = False

    @property
    def reads_learned_features(self) -> bool:
        """Whether the estimate depends on the calibration nets' learned features. A "relative" estimator reads only
        each view's geometry (its disagreement with the fused point, spreads and aspect): add-camera then has
        nothing to align to it (towerkit.train.camera_ops)."""
        return not (self.anchored and self.relative is not None)

    def _last_hidden(self, sequence: torch.Tensor, used: torch.Tensor) -> torch.Tensor:
        compacted, lengths = compact_used(sequence, used)
        if self.fast_recurrence and supports(self.lstm):
            return lstm_last_output(self.lstm, compacted, lengths)
        outputs, _ = self.lstm(compacted)
        positions = torch.arange(sequence.shape[1], device=sequence.device, dtype=sequence.dtype)
        last = (positions.view(1, -1) == (lengths.clamp_min(1.0) - 1.0).unsqueeze(1)).to(sequence.dtype)
        return (outputs * last.unsqueeze(-1)).sum(dim=1)

    def forward(self, features: torch.Tensor, used: torch.Tensor) -> torch.Tensor:
        if not self.anchored:
            return self.head(self._last_hidden(features, used))
        # Anchored: the used views' geometric points fused by least squares, plus a learned correction.
        clean = torch.where(used.unsqueeze(-1), features, torch.zeros_like(features))
        geometry = clean[..., -GEOMETRIC_DIMS:]
        anchor = fuse_views(geometry, used)
        if self.relative is None:
            correction = self.head(torch.cat([self._last_hidden(features, used), anchor], dim=1))
        else:
            disagreement = geometry[..., 0:3] - anchor.unsqueeze(1)
            along_ray = (disagreement * geometry[..., 3:6]).sum(dim=-1, keepdim=True) * torch.exp(-geometry[..., 7:8])
            views = self.relative(torch.cat([disagreement, along_ray, geometry[..., 6:9]], dim=-1))
            # In units of the fused point's along-ray spread: a correction of tens of metres at 10 NM is a few
            # metres at 2 NM, where the loss (dominated by the far errors) would otherwise leave it noisy.
            if self.fused_scale:
                spread = fused_spread(geometry, used)
            else:
                information = (torch.exp(-2.0 * geometry[..., 7]) * used.to(geometry.dtype)).sum(dim=1, keepdim=True)
                spread = torch.rsqrt(information.clamp_min(1e-12))
            correction = self.head(self._last_hidden(views, used)) * spread
        return anchor[:, : self.n_outputs] + correction
