"""Airport and camera descriptors: frozen pydantic models loaded from YAML with file:line:col errors."""

from towerkit.descriptors.loading import descriptor_sha256, load_airport, load_camera, load_model
from towerkit.descriptors.models import Airport, Camera, Fix, Ils, Intrinsics, Orientation, Position, Runway, Threshold
from towerkit.descriptors.registry import Registry, default_root

__all__ = [
    "Airport", "Camera", "Fix", "Ils", "Intrinsics", "Orientation", "Position", "Registry", "Runway", "Threshold",
    "default_root", "descriptor_sha256", "load_airport", "load_camera", "load_model",
]
