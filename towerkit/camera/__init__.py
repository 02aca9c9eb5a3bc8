"""Camera projection exactly as docs/CONVENTIONS.md section 4 (OpenCV model through cv2.projectPoints)."""

from towerkit.camera.model import CameraModel, camera_rotation_from_enu

__all__ = ["CameraModel", "camera_rotation_from_enu"]
