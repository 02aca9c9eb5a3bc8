"""Detection: find aircraft boxes in camera frames, behind one tiny protocol and an entry-point registry.

Backends (`oracle`, `contrast`, `onnx-yolo`, and plugins such as `motion`) are listed and loaded by name through
the entry-point group `towerkit.detectors`; tiling (the paper's auto-segmentation), ROI tracking and temporal
integration wrap any of them. Importing this package loads neither OpenCV nor onnxruntime; a backend loads them
when it is created.

Example::

    from towerkit.detect import TiledDetector, create_detector

    detector = TiledDetector(create_detector("contrast"))
    dets = detector(frame_bgr)            # Detections: xywh (N, 4) px, score (N,), class_id (N,)
    for (x, y, w, h), score in zip(dets.xywh, dets.score):
        print(f"aircraft at ({x:.1f}, {y:.1f}) px, {w:.1f} x {h:.1f} px, score {score:.2f}")
"""

from towerkit.detect.detections import Detections
from towerkit.detect.nms import nms
from towerkit.detect.protocol import Detector, DetectorFactory, DetectorInfo, check_frame
from towerkit.detect.registry import DetectorEntry, DetectorRegistry, create_detector, list_detectors
from towerkit.detect.roi import RoiTracker, RoiTrackerConfig
from towerkit.detect.temporal import RunningMean, TemporalMean
from towerkit.detect.tiling import TiledDetector, TilingConfig

__all__ = [
    "Detections", "Detector", "DetectorEntry", "DetectorFactory", "DetectorInfo", "DetectorRegistry", "RoiTracker",
    "RoiTrackerConfig", "RunningMean", "TemporalMean", "TiledDetector", "TilingConfig", "check_frame", "create_detector",
    "list_detectors", "nms",
]
