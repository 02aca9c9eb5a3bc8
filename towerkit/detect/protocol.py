"""The `Detector` protocol: the whole contract between towerkit and a detection backend.

A backend is any object with `__call__(image) -> Detections` and an `info` attribute; towerkit never subclasses
or inspects it further, so a plugin needs nothing but this file and `Detections`. Backends are built by factories,
`factory(**settings) -> Detector`, registered under the entry-point group `towerkit.detectors`; the settings come
from the command line (`--setting k=v`) or a bundle, so a factory validates them (a frozen pydantic model is the
usual way) and raises `DetectorError` naming the bad setting.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.detect.detections import Detections
from towerkit.errors import DetectorError

__all__ = ["Detector", "DetectorFactory", "DetectorInfo", "check_image"]


class DetectorInfo(BaseModel):
    """What a detector says about itself; tiling and the CLI read it, nothing else does."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = Field(min_length=1)
    version: str = "0"
    input_size_px: tuple[int, int] | None = None  # (width, height) the backend wants, None = any size
    wants_tiling: bool = False  # True when the backend should see 640-px tiles, not whole frames
    temporal_frames: int = Field(1, ge=1, le=64)  # the running mean (frames) the backend is tuned on: the CLI,
    # the bundle and the runtime feed it that mean unless told otherwise (`towerkit.detect.temporal`); 1 = none
    #: The backend reads grey (it converts BGR to grey first): it may be handed H x W uint8 grey images, and then
    #: the stage averages grey frames and the video readers decode to grey (`towerkit.detect.decode`), which saves
    #: the decoder's colour conversion and all full-frame work in tracking mode.
    accepts_grey: bool = False
    #: Detections scored below this may continue an aircraft the stage is following but never start one
    #: (`towerkit.detect.roi.BoxSelector`): the contrast detector scores its blobs below the horizon so, because
    #: the ground is where the false alarms are, while an aircraft in its last NM is seen against it. 0 = any.
    continuation_score: float = Field(0.0, ge=0.0, le=1.0)
    #: Consecutive frames a new aircraft must be seen in before the stage hands it on once an aircraft has left
    #: the view (`RoiConfig.confirm_frames` overrides it): a backend with isolated false alarms (the contrast
    #: detector's sensor-noise blobs) asks for 2.
    confirm_frames: int = Field(1, ge=1, le=30)


@runtime_checkable
class Detector(Protocol):
    """Finds aircraft in one image (one video frame or a tile of it): `image` is H x W x 3 uint8 BGR (OpenCV order);
    boxes in that image's pixels.

    A detector must not modify `image` and may keep state between calls (the oracle counts frames, a motion
    detector keeps a background model), so give each video stream its own instance.
    """

    info: DetectorInfo

    def __call__(self, image: np.ndarray) -> Detections: ...


class DetectorFactory(Protocol):
    """Builds a detector from settings (strings, numbers, lists: what YAML and `--setting k=v` give)."""

    def __call__(self, **settings: Any) -> Detector: ...


def check_image(image: Any, grey: bool = False) -> np.ndarray:
    """Return `image` unchanged if it is an H x W x 3 uint8 array (or, with `grey`, also an H x W uint8 one), else
    raise DetectorError saying what it was."""
    colour = isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3
    ok = colour or (grey and isinstance(image, np.ndarray) and image.ndim == 2)
    if not ok or image.dtype != np.uint8:
        got = f"{type(image).__name__} {getattr(image, 'dtype', '')} {getattr(image, 'shape', '')}".strip()
        wanted = "an H x W x 3 uint8 BGR or H x W uint8 grey" if grey else "an H x W x 3 uint8 BGR"
        raise DetectorError(f"an image must be {wanted} numpy array; received {got}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise DetectorError(f"an image must not be empty; received shape {image.shape}")
    return image


def check_frame(frame: Any) -> np.ndarray:
    """Deprecated name of `check_image` (towerkit 0.1 plugins call it); warns once per call site and forwards."""
    import warnings

    warnings.warn("towerkit.detect.protocol.check_frame is deprecated; use check_image", DeprecationWarning,
                  stacklevel=2)
    return check_image(frame)
