"""`onnx-yolo`: any YOLO ONNX export (v5, v7 grid or end-to-end, v8, 11) run with onnxruntime (CPU by default).

The model file comes from the settings (`model=PATH`); nothing is downloaded. Each image is letterboxed to the
model's input (its fixed size, else `input_size`, else the `imgsz` an Ultralytics export records), converted to RGB
float in [0, 1] NCHW, run, decoded by layout (`yolo_decode`), filtered by class (`classes`: names or indices; by
default the classes the model's metadata names as aircraft, `yolo_metadata.resolve_classes`) and score, merged per
class with `cv2.dnn.NMSBoxesBatched` and mapped back to the image's pixels. A model with a dynamic batch axis
runs all tiles of a frame in one `session.run` (`detect_batch`, used by towerkit.detect.tiling).
`providers` picks onnxruntime execution providers (CUDA, TensorRT where installed); docs/DETECTORS.md. The session uses explicit thread
counts and does not spin-wait (`session.intra_op.allow_spinning = 0`): it shares two cores with OpenCV and video
decoding. YOLO-class models cost ~230 ms per 640 tile here (docs/CONVENTIONS.md section 10): use them for (re-)acquisition, with
ROI mode or the contrast detector for tracking.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from towerkit.detect.backends.letterbox import letterbox, unletterbox_xywh
from towerkit.detect.backends.yolo_decode import decode, detect_layout
from towerkit.detect.backends.yolo_metadata import model_metadata, resolve_classes
from towerkit.detect.detections import Detections
from towerkit.detect.protocol import DetectorInfo, check_image
from towerkit.errors import DetectorError

__all__ = ["OnnxYoloDetector", "OnnxYoloSettings", "create"]


class OnnxYoloSettings(BaseModel):
    """Settings of the ONNX YOLO backend."""

    model_config = ConfigDict(frozen=True, extra="forbid", protected_namespaces=())

    model: Path = Field(description="the YOLO .onnx export (nothing is downloaded)")
    layout: Literal["auto", "e2e", "v5", "v8"] = Field("auto", description="output layout; auto: from its shape")
    num_classes: int | None = Field(None, ge=1)  # resolves ambiguous output shapes
    #: Class names or indices to keep; "auto": the classes the model's metadata names as aircraft (a one-class
    #: model's only class; COCO airplane = 4 for an unnamed multi-class model); None keeps every class.
    classes: list[int | str] | Literal["auto"] | None = Field(
        "auto", description="class names or indices to keep; auto: the model's aircraft classes; null: every class")
    score_threshold: float = Field(0.25, ge=0.0, le=1.0, description="minimum class score")
    nms_iou: float = Field(0.45, ge=0.0, le=1.0)
    input_size: tuple[int, int] | None = Field(
        None, description="(width, height) for a dynamic input; default: the export's imgsz metadata, else 640x640")
    rgb: bool = True  # YOLO exports take RGB; set False for a model trained on BGR
    intra_op_threads: int = Field(1, ge=1)
    inter_op_threads: int = Field(1, ge=1)
    output_name: str | None = None  # which output holds the boxes (default: the first)
    #: onnxruntime execution providers in order of preference, e.g. [CUDAExecutionProvider, CPUExecutionProvider]
    providers: list[str] = Field(["CPUExecutionProvider"], description="onnxruntime execution providers, in order")

    @field_validator("classes", "providers", mode="before")
    @classmethod
    def _comma_list(cls, value: Any) -> Any:
        """`classes=airplane,helicopter` / `providers=CUDAExecutionProvider` from the command line -> lists."""
        if isinstance(value, str) and value != "auto":
            return [int(v) if v.strip().isdigit() else v.strip() for v in value.split(",") if v.strip()]
        if isinstance(value, int) and not isinstance(value, bool):
            return [value]
        return value


def _session(path: Path, settings: OnnxYoloSettings) -> Any:
    import onnxruntime as ort

    if not path.is_file():
        raise DetectorError(f"onnx-yolo: model file {path} does not exist; pass model=PATH to a YOLO .onnx export "
                            "(nothing is downloaded)")
    options = ort.SessionOptions()
    options.intra_op_num_threads = settings.intra_op_threads
    options.inter_op_num_threads = settings.inter_op_threads
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.add_session_config_entry("session.inter_op.allow_spinning", "0")
    options.log_severity_level = 3
    available = ort.get_available_providers()
    missing = [p for p in settings.providers if p not in available]
    if missing or not settings.providers:
        raise DetectorError(f"onnx-yolo: execution providers {missing or settings.providers} are not available in this "
                            f"onnxruntime; available: {', '.join(available)}")
    try:
        return ort.InferenceSession(str(path), sess_options=options, providers=list(settings.providers))
    except Exception as exc:  # onnxruntime raises its own exception types for unreadable or invalid files
        raise DetectorError(f"onnx-yolo: {path} is not a loadable ONNX model ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0] if str(exc) else 'no detail'})") from exc


class OnnxYoloDetector:
    """Callable `image -> Detections` over one onnxruntime session (fine for several cameras in sequence)."""

    def __init__(self, settings: OnnxYoloSettings) -> None:
        self.settings = settings
        self.session = _session(settings.model, settings)
        inputs = self.session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            shapes = [(i.name, i.shape) for i in inputs]
            raise DetectorError(f"onnx-yolo: {settings.model} must take one NCHW image input; it takes {shapes}")
        self._input = inputs[0]
        self._dtype = np.float16 if self._input.type == "tensor(float16)" else np.float32
        self.class_names, self._metadata_size = model_metadata(self.session.get_modelmeta().custom_metadata_map)
        self.input_width_px, self.input_height_px = self._input_size()
        #: True when the input's batch axis is dynamic: several tiles go through one session.run.
        self.batched = not (isinstance(self._input.shape[0], int) and self._input.shape[0] > 0)
        names = [o.name for o in self.session.get_outputs()]
        if settings.output_name is not None and settings.output_name not in names:
            raise DetectorError(f"onnx-yolo: {settings.model} has no output {settings.output_name!r}; "
                                f"outputs: {', '.join(names)}")
        self._output = settings.output_name or names[0]
        self._layout: str | None = None if settings.layout == "auto" else settings.layout
        self._classes: list[int] | None = None
        self._classes_resolved = False
        if self.class_names or settings.num_classes or settings.classes is None or settings.classes != "auto":
            self._resolve_classes(settings.num_classes)  # fail at construction when the request cannot be met
        self.info = DetectorInfo(name="onnx-yolo", version="1", wants_tiling=True,
                                 input_size_px=(self.input_width_px, self.input_height_px))

    def _input_size(self) -> tuple[int, int]:
        _, _, h, w = self._input.shape
        fixed = isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0
        wanted = self.settings.input_size
        if fixed:
            if wanted is not None and tuple(wanted) != (w, h):
                raise DetectorError(f"onnx-yolo: input_size {wanted} conflicts with the model's fixed input "
                                    f"{w}x{h}; drop input_size")
            return int(w), int(h)
        if wanted is None:
            return self._metadata_size or (640, 640)
        return int(wanted[0]), int(wanted[1])

    def _resolve_classes(self, num_classes: int | None) -> list[int] | None:
        if not self._classes_resolved:
            self._classes = resolve_classes(self.settings.classes, self.class_names, num_classes, str(self.settings.model))
            self._classes_resolved = True
        return self._classes

    def _num_classes(self, shape: tuple[int, ...]) -> int | None:
        if self.settings.num_classes is not None or self._layout == "e2e":
            return self.settings.num_classes
        return shape[2] - 5 if self._layout == "v5" else shape[1] - 4

    def preprocess(self, image: np.ndarray) -> tuple[np.ndarray, Any]:
        """The (1, 3, H, W) input tensor for `image` and its letterbox parameters."""
        boxed, box = letterbox(image, self.input_width_px, self.input_height_px)
        if self.settings.rgb:
            boxed = boxed[:, :, ::-1]
        tensor = np.ascontiguousarray(boxed.transpose(2, 0, 1)[None], dtype=self._dtype)
        tensor *= self._dtype(1.0 / 255.0)
        return tensor, box

    def __call__(self, image: np.ndarray) -> Detections:
        check_image(image)
        tensor, box = self.preprocess(image)
        (raw,) = self.session.run([self._output], {self._input.name: tensor})
        return self._postprocess(raw, box)

    def detect_batch(self, images: list[np.ndarray]) -> list[Detections]:
        """Detections of each image, all in one `session.run` when the batch axis is dynamic (else one by one);
        the same boxes as calling the detector on each image."""
        if not self.batched or len(images) < 2:
            return [self(image) for image in images]
        prepared = [self.preprocess(check_image(image)) for image in images]
        batch = np.concatenate([tensor for tensor, _ in prepared])
        (raw,) = self.session.run([self._output], {self._input.name: batch})
        if raw.ndim == 2:  # end-to-end rows carry their batch index
            return [self._postprocess(raw[raw[:, 0] == i] - np.eye(1, raw.shape[1])[0] * i, box)
                    for i, (_, box) in enumerate(prepared)]
        return [self._postprocess(raw[i:i + 1], box) for i, (_, box) in enumerate(prepared)]

    def _postprocess(self, raw: np.ndarray, box: Any) -> Detections:
        import cv2

        s = self.settings
        if self._layout is None:
            self._layout = detect_layout(raw.shape, s.num_classes)
        classes = self._resolve_classes(self._num_classes(tuple(raw.shape)))
        xywh, score, cls = decode(raw, self._layout, s.score_threshold, classes)
        if len(xywh) == 0:
            return Detections.empty()
        top_left = np.column_stack([xywh[:, :2] - xywh[:, 2:] / 2, xywh[:, 2:]])
        keep = cv2.dnn.NMSBoxesBatched(top_left.tolist(), score.tolist(), cls.tolist(), s.score_threshold,
                                       s.nms_iou)
        keep = np.asarray(keep, dtype=np.int64).reshape(-1)
        return Detections(unletterbox_xywh(xywh[keep], box), score[keep], cls[keep])


def create(**settings: Any) -> OnnxYoloDetector:
    """Entry point `onnx-yolo`: OnnxYoloSettings(**settings); `model` is required."""
    if "model" not in settings:
        raise DetectorError("onnx-yolo needs model=PATH (a YOLO .onnx export)")
    return OnnxYoloDetector(OnnxYoloSettings(**settings))


create.settings_model = OnnxYoloSettings  # type: ignore[attr-defined]  # `towerkit detectors show onnx-yolo`
