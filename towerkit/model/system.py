"""PositionModel: every camera's CalibrationNet + AuxHead and the shared CoordinateEstimator, as one module.

Camera slots are the model's camera ids in sorted order; batches are (B, N, 4) pixel boxes plus a (B, N) bool
`detected` (which cameras gave a box); `used` = detected minus what a camera's usable range leaves out (`usable`). Parameters are keyed by camera id (`calibration.<id>.*`, `aux.<id>.*`), so
adding or removing a camera never renames another camera's tensors.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
from torch import nn

from towerkit.model.config import NetworkConfig
from towerkit.model.geometry import CameraPose
from towerkit.model.networks import AuxHead, CalibrationNet, CoordinateEstimator

_MODULE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


@dataclass(frozen=True)
class CameraShape:
    """What a CalibrationNet needs to know about its camera: the image size its pixel boxes refer to."""

    camera_id: str
    width_px: int
    height_px: int
    #: The camera's view is left out when its box is narrower than this and another camera saw the aircraft
    #: (towerkit.camera.usable; chosen by add-camera; 0 = always used).
    min_box_width_px: float = 0.0
    #: The camera in the runway frame, from its descriptor: needed to build a geometry-anchored model's new
    #: calibration net (a loaded one gets it from its weights file).
    pose: CameraPose | None = None


@dataclass
class Outputs:
    """One forward pass: features (B, N, F), aux predictions (B, N, O), estimator prediction (B, O); all normalised."""

    features: torch.Tensor
    aux: torch.Tensor
    estimate: torch.Tensor


class TargetScaler(nn.Module):
    """Runway-frame target standardisation (training mean/std as buffers): metres <-> the normalised space."""

    def __init__(self, n_outputs: int) -> None:
        super().__init__()
        self.register_buffer("mean_m", torch.zeros(n_outputs, dtype=torch.float64))
        self.register_buffer("std_m", torch.ones(n_outputs, dtype=torch.float64))

    def set(self, mean_m: Sequence[float], std_m: Sequence[float]) -> None:
        self.mean_m.copy_(torch.as_tensor(mean_m, dtype=torch.float64))
        self.std_m.copy_(torch.as_tensor(std_m, dtype=torch.float64))

    def normalise(self, target_m: torch.Tensor) -> torch.Tensor:
        """(B, O) metres (any float dtype) -> (B, O) float32 normalised."""
        return ((target_m.to(torch.float64) - self.mean_m) / self.std_m).to(torch.float32)

    def to_metres(self, normalised: torch.Tensor) -> torch.Tensor:
        """(B, O) normalised -> (B, O) float64 metres (float64 so 18 km + 1 m does not lose the metre)."""
        return normalised.to(torch.float64) * self.std_m + self.mean_m


class PositionModel(nn.Module):
    """The full paper model for a fixed set of cameras (sorted ids)."""

    def __init__(self, config: NetworkConfig, cameras: Sequence[CameraShape]) -> None:
        super().__init__()
        ordered = sorted(cameras, key=lambda c: c.camera_id)
        ids = [c.camera_id for c in ordered]
        if not ids:
            raise ValueError("a PositionModel needs at least one camera")
        if len(set(ids)) != len(ids):
            raise ValueError(f"camera ids must be unique, got {ids}")
        for camera_id in ids:
            if not _MODULE_KEY.match(camera_id):
                raise ValueError(f"camera id {camera_id!r} must use only letters, digits, '-' and '_'")
        self.config = config
        self.cameras: tuple[CameraShape, ...] = tuple(ordered)
        self.calibration = nn.ModuleDict(
            {c.camera_id: CalibrationNet(config, c.width_px, c.height_px, c.pose) for c in ordered}
        )
        self.aux = nn.ModuleDict({c.camera_id: AuxHead(config) for c in ordered})
        self.estimator = CoordinateEstimator(config)
        self.target_scaler = TargetScaler(config.n_outputs)

    def set_min_box_width(self, camera_id: str, width_px: float) -> None:
        """Set one camera's usable range (towerkit.camera.usable); recorded in the run's config.json."""
        self.cameras = tuple(
            CameraShape(c.camera_id, c.width_px, c.height_px, float(width_px), c.pose) if c.camera_id == camera_id else c
            for c in self.cameras
        )

    def usable(self, boxes_px: torch.Tensor, detected: torch.Tensor) -> torch.Tensor:
        """The views the estimator reads: `detected` minus boxes below their camera's minimum width when another
        camera saw the aircraft (the torch twin of towerkit.camera.usable.usable_views)."""
        widths = [c.min_box_width_px for c in self.cameras]
        if not any(w > 0.0 for w in widths):
            return detected
        small = detected & (boxes_px[..., 2] < torch.tensor(widths, dtype=boxes_px.dtype))
        others = (detected & ~small).any(dim=1, keepdim=True)
        return detected & ~(small & others)

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return tuple(c.camera_id for c in self.cameras)

    def features(self, boxes_px: torch.Tensor, detected: torch.Tensor, learned_only: bool = False) -> torch.Tensor:
        """(B, N, 4) px boxes, (B, N) detected -> (B, N, F) features; other slots get the feature of a dummy box.
        `learned_only` as in `camera_features`."""
        return torch.stack(
            [self.camera_features(camera_id, boxes_px[:, i], detected[:, i], learned_only)
             for i, camera_id in enumerate(self.camera_ids)],
            dim=1,
        )

    def camera_features(self, camera_id: str, boxes_px: torch.Tensor, detected: torch.Tensor,
                        learned_only: bool = False) -> torch.Tensor:
        """(B, 4) px boxes of one camera, (B,) detected -> (B, F); missed rows get the feature of a dummy box
        (finite, so a masked-out slot never turns a loss or a gradient into NaN). `learned_only`: the calibration
        MLP's part alone, without an anchored model's geometry (what the aux head reads; add-camera's stage 1)."""
        dummy = torch.tensor([0.0, 0.0, 8.0, 8.0], dtype=boxes_px.dtype)
        net = self.calibration[camera_id]
        boxes = torch.where(detected.unsqueeze(-1), boxes_px, dummy)
        return net.learned(boxes) if learned_only else net(boxes)

    def aux_predictions(self, features: torch.Tensor) -> torch.Tensor:
        """(B, N, F) -> (B, N, O) each camera's aux-head prediction (normalised)."""
        learned = features[..., : self.config.feature_dim]  # an anchored model's geometry is not the aux head's
        return torch.stack([self.aux[camera_id](learned[:, i]) for i, camera_id in enumerate(self.camera_ids)], dim=1)

    def forward(self, boxes_px: torch.Tensor, detected: torch.Tensor) -> Outputs:
        """Features and aux predictions of every detected view; the estimate from the used ones."""
        features = self.features(boxes_px, detected)
        estimate = self.estimator(features, self.usable(boxes_px, detected))
        return Outputs(features=features, aux=self.aux_predictions(features), estimate=estimate)

    def estimate_m(self, boxes_px: torch.Tensor, used: torch.Tensor) -> torch.Tensor:
        """(B, N, 4), (B, N) views to use (`usable(boxes_px, detected)`) -> (B, O) float64 runway-frame metres
        from the estimator (no aux heads evaluated)."""
        return self.target_scaler.to_metres(self.estimator(self.features(boxes_px, used), used))

    def standardisation(self) -> dict[str, dict[str, list[float]]]:
        """The normalisation constants, as plain lists for config.json."""
        boxes = {
            camera_id: {"mean": net.feature_mean.tolist(), "std": net.feature_std.tolist()}
            for camera_id, net in self.calibration.items()
        }
        return {
            "box_features": boxes,  # type: ignore[dict-item]
            "target": {"mean_m": self.target_scaler.mean_m.tolist(), "std_m": self.target_scaler.std_m.tolist()},
        }


def with_cameras(
    model: PositionModel, cameras: Sequence[CameraShape], keep: Mapping[str, str] | None = None
) -> PositionModel:
    """A new PositionModel over `cameras`, copying the estimator, the scaler and every kept camera's tensors.

    `keep` maps new camera id -> existing camera id whose calibration/aux weights to copy (default: same id when it
    exists). Cameras without a source start freshly initialised. The source model is not modified.
    """
    new = PositionModel(model.config, cameras)
    sources = dict(keep) if keep is not None else {c: c for c in new.camera_ids if c in model.camera_ids}
    with torch.no_grad():
        new.estimator.load_state_dict(model.estimator.state_dict())
        new.target_scaler.load_state_dict(model.target_scaler.state_dict())
        for target, source in sources.items():
            new.calibration[target].load_state_dict(model.calibration[source].state_dict())
            new.aux[target].load_state_dict(model.aux[source].state_dict())
    return new
