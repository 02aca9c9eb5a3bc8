"""Torch networks of the paper (section IV.B-C): per-camera calibration nets and aux heads, the LSTM estimator.

Example::

    import torch
    from towerkit.model import CameraShape, NetworkConfig, PositionModel

    model = PositionModel(NetworkConfig(), [CameraShape("cam-a", 1920, 1080), CameraShape("cam-b", 1920, 1080)])
    boxes = torch.tensor([[[960.0, 540.0, 12.0, 4.0], [900.0, 500.0, 9.0, 3.0]]])  # (B, N, 4) pixel boxes
    detected = torch.tensor([[True, False]])                                      # cam-b missed it
    used = model.usable(boxes, detected)                                          # each camera's usable range
    along_cross_m = model.estimate_m(boxes, used)                                 # (B, 2) runway frame, metres

This package (with `towerkit.train` and the ONNX export) is the only one that imports torch.
"""

from towerkit.model.config import TARGET_NAMES, NetworkConfig
from towerkit.model.networks import AuxHead, CalibrationNet, CoordinateEstimator, compact_used
from towerkit.model.normalize import box_features_np, fit_standardisation
from towerkit.model.system import CameraShape, Outputs, PositionModel, TargetScaler, with_cameras

__all__ = [
    "TARGET_NAMES", "AuxHead", "CalibrationNet", "CameraShape", "CoordinateEstimator", "NetworkConfig", "Outputs",
    "PositionModel", "TargetScaler", "box_features_np", "compact_used", "fit_standardisation", "with_cameras",
]
