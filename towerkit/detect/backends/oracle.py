"""`oracle`: the standard test double. It ignores the pixels and reports the true boxes through the noise model.

Every stage after detection can be tested against it without a video or a trained detector: the boxes are exactly
what `towerkit.detect.noise.DetectorNoise` says a real detector would give (centre and size jitter, size-dependent
misses, optional false positives). Frames are counted from `start_frame`; the noise of frame i is drawn from
`numpy.random.default_rng([seed, i])`, so a frame's boxes do not depend on which frames were asked for before.

Truth comes from a callable `frame_index -> boxes (N, 4)` or `-> (boxes, visible)`, a list/array indexed by frame,
or (from the command line) `truth_csv=PATH camera_id=ID` with the truth CSV schema of `towerkit.detect.io`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.detect.detections import Detections
from towerkit.detect.protocol import DetectorInfo, check_image
from towerkit.errors import DetectorError

__all__ = ["OracleDetector", "OracleSettings", "create", "oracle_spec"]

TruthFn = Callable[[int], Any]


class OracleSettings(BaseModel):
    """Settings of the oracle that can come from the command line or a bundle."""

    model_config = ConfigDict(frozen=True, extra="forbid", coerce_numbers_to_str=True)

    truth_csv: Path | None = None
    camera_id: str | None = None
    scenario_id: str | None = None
    seed: int = 0
    start_frame: int = Field(0, ge=0)
    class_id: int = 4  # COCO airplane, like the YOLO backends
    false_positive_score: float = Field(0.3, ge=0.0, le=1.0)


def _truth_from_csv(settings: OracleSettings) -> TruthFn:
    from towerkit.detect.io import read_truth_csv

    table = read_truth_csv(settings.truth_csv, settings.camera_id, settings.scenario_id)
    if settings.camera_id is None and table["camera_id"].nunique() > 1:
        raise DetectorError(f"oracle: {settings.truth_csv} holds several cameras; set camera_id")
    frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    cols = ["true_x_px", "true_y_px", "true_w_px", "true_h_px"]
    for frame_index, rows in table.groupby("frame", sort=True):
        frames[int(frame_index)] = (rows[cols].to_numpy(np.float64), rows["visible"].to_numpy(bool))
    empty = (np.zeros((0, 4)), np.zeros(0, dtype=bool))
    return lambda i: frames.get(i, empty)


def _truth_from_sequence(truth: Sequence[Any] | np.ndarray) -> TruthFn:
    def lookup(i: int) -> Any:
        return truth[i] if 0 <= i < len(truth) else np.zeros((0, 4))
    return lookup


def _noise_model(noise: Any) -> Any:
    """A DetectorNoise, or None for exact boxes, from a model instance, a NoiseConfig, a dict or a keyword."""
    from towerkit.detect.noise import DetectorNoise, NoiseConfig

    if noise is None or noise == "default":
        return DetectorNoise()
    if noise == "none":
        return None
    if isinstance(noise, NoiseConfig):
        return DetectorNoise(noise)
    if isinstance(noise, dict):
        return DetectorNoise(NoiseConfig(**noise))
    if hasattr(noise, "observe"):
        return noise
    raise DetectorError(f"oracle: noise must be 'default', 'none', NoiseConfig fields or a noise model; "
                        f"received {noise!r}")


class OracleDetector:
    """Truth boxes through a noise model; one instance per video (it counts frames)."""

    def __init__(self, truth: TruthFn, noise: Any, settings: OracleSettings) -> None:
        self.truth = truth
        self.noise = noise
        self.settings = settings
        self.frame_index = settings.start_frame
        self.info = DetectorInfo(name="oracle", version="1", input_size_px=None, wants_tiling=False)

    def __call__(self, image: np.ndarray) -> Detections:
        check_image(image)
        height, width = image.shape[:2]
        dets = self.detect_index(self.frame_index, (width, height))
        self.frame_index += 1
        return dets

    def detect_index(self, frame_index: int, image_size_px: tuple[int, int]) -> Detections:
        """Detections of frame `frame_index` in an image of (width, height) px; does not advance the counter."""
        boxes, visible = _split_truth(self.truth(frame_index), frame_index)
        if self.noise is None:
            w, h = image_size_px
            inside = (boxes[:, 0] >= -0.5) & (boxes[:, 0] < w - 0.5) & (boxes[:, 1] >= -0.5) & (boxes[:, 1] < h - 0.5)
            keep = visible & inside & np.isfinite(boxes).all(axis=1)
            found, scores = boxes[keep], np.ones(int(keep.sum()))
        else:
            rng = np.random.default_rng([self.settings.seed, frame_index])
            detected, noisy = self.noise.observe(boxes, visible, image_size_px, rng)
            found, scores = noisy[detected], np.ones(int(np.sum(detected)))
            if hasattr(self.noise, "false_positives"):
                extra = np.asarray(self.noise.false_positives(image_size_px, rng), dtype=np.float64).reshape(-1, 4)
                found = np.concatenate([found, extra])
                scores = np.concatenate([scores, np.full(len(extra), self.settings.false_positive_score)])
        return Detections(found, scores, np.full(len(found), self.settings.class_id))


def _split_truth(value: Any, frame_index: int) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(value, tuple) and len(value) == 2:
        boxes, visible = value
    else:
        boxes, visible = value, None
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.size == 0:
        boxes = boxes.reshape(0, 4)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise DetectorError(f"oracle: truth for frame {frame_index} must be boxes (N, 4) xywh; "
                            f"received shape {boxes.shape}")
    visible = np.ones(len(boxes), dtype=bool) if visible is None else np.asarray(visible, dtype=bool).reshape(-1)
    if visible.shape != (len(boxes),):
        raise DetectorError(f"oracle: frame {frame_index} has {len(boxes)} boxes but {visible.size} visible flags")
    return boxes, visible


def create(truth: TruthFn | Sequence[Any] | np.ndarray | None = None, noise: Any = None,
           **settings: Any) -> OracleDetector:
    """Entry point `oracle`: `truth` (callable or per-frame sequence) or `truth_csv=...`, plus OracleSettings;
    `noise` may be a DetectorNoise, a NoiseConfig, a dict of its fields, "default" or "none"."""
    config = OracleSettings(**settings)
    if truth is None and config.truth_csv is None:
        raise DetectorError("oracle needs truth: pass truth=callable/array in Python or truth_csv=PATH "
                            "(with camera_id=ID) on the command line")
    if truth is not None and config.truth_csv is not None:
        raise DetectorError("oracle: give either truth or truth_csv, not both")
    if truth is None:
        source = _truth_from_csv(config)
    elif callable(truth):
        source = truth
    else:
        source = _truth_from_sequence(truth)
    return OracleDetector(source, _noise_model(noise), config)


def oracle_spec(seed: int, noise: Any = None, truth_csv: Mapping[str, str | Path] | None = None) -> Any:
    """The oracle as a detection stage (a `DetectorSpec`): whole frames (its boxes come from truth, not pixels, so
    no tiles and no running mean), frame i's noise drawn from (seed, i), through `noise` (a NoiseConfig or its
    fields; None: the default model) and, per camera, the truth file `truth_csv[camera_id]` (None: the caller passes
    `truth=` to the backend). The demo's clip and the benchmark's video stage both score their oracle rows with it."""
    from towerkit.detect.spec import DetectorSpec

    settings: dict[str, Any] = {"seed": int(seed)}
    if noise is not None:
        settings["noise"] = noise.model_dump(mode="json") if hasattr(noise, "model_dump") else dict(noise)
    cameras = {c: {"truth_csv": str(path), "camera_id": c} for c, path in (truth_csv or {}).items()}
    return DetectorSpec(backend="oracle", mode="direct", settings=settings, camera_settings=cameras)


create.settings_model = OracleSettings  # type: ignore[attr-defined]  # `towerkit detectors show oracle`
