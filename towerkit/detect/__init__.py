"""Detection: find aircraft boxes in camera frames, behind one tiny protocol and an entry-point registry.

Backends (`oracle`, `contrast`, `onnx-yolo`, and plugins such as `motion`) are listed and loaded by name through
the entry-point group `towerkit.detectors`. One detection stage (`DetectionStage`, built from a `DetectorSpec`)
runs any of them for `towerkit detect` and the runtime: the running mean of frames, tiling (the paper's
auto-segmentation) or ROI around the aircraft, and the choice of the aircraft's box (`BoxSelector`). The detector
error model (`towerkit.detect.noise`) is here too: the oracle and the simulator draw detections from it.
Importing this package loads neither OpenCV nor onnxruntime; a backend loads them when it is created.

Example::

    from towerkit.detect import DetectorSpec, detection_stage

    stage = detection_stage(DetectorSpec(backend="contrast", mode="tiled"), "wsss-cam1")
    result = stage(image_bgr)             # every detection, and which one is the aircraft
    for (x, y, w, h), score in zip(result.detections.xywh, result.detections.score):
        print(f"box at ({x:.1f}, {y:.1f}) px, {w:.1f} x {h:.1f} px, score {score:.2f}")
    print("aircraft:", result.chosen_xywh)
"""

from towerkit.detect.detections import Detections
from towerkit.detect.nms import nms
from towerkit.detect.protocol import Detector, DetectorFactory, DetectorInfo, check_image
from towerkit.detect.registry import DetectorEntry, DetectorRegistry, create_detector, list_detectors
from towerkit.detect.roi import BoxSelector, RoiConfig
from towerkit.detect.spec import DetectorSpec
from towerkit.detect.stage import DetectionStage, StageResult, detection_stage
from towerkit.detect.temporal import RunningMean
from towerkit.detect.tiling import TiledDetector, TilingConfig

__all__ = [
    "BoxSelector", "DetectionStage", "Detections", "Detector", "DetectorEntry", "DetectorFactory", "DetectorInfo",
    "DetectorRegistry", "DetectorSpec", "RoiConfig", "RunningMean", "StageResult", "TiledDetector", "TilingConfig",
    "check_image", "create_detector", "detection_stage", "list_detectors", "nms",
]
