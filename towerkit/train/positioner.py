"""The torch positioner: a trained run directory's model on boxes per camera -> runway-frame metres.

The ONNX bundle (`towerkit.bundle.OnnxPositioner`) does the same job without torch; both are a
`towerkit.positioning.Positioner` and return the same `RunwayPositions`.

Example::

    from towerkit.train import TorchPositioner

    positioner = TorchPositioner.load("runs/wsss")
    position = positioner.predict({"wsss-cam1": (1010.2, 533.0, 9.1, 3.4), "wsss-cam2": None})
    print(position.along_m, position.cross_m, position.cameras_used)
    lat, lon, _ = positioner.frame.runway_to_geodetic(position.along_m, position.cross_m, 0.0)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import torch

from towerkit.data import FrameSets
from towerkit.descriptors import Airport, Camera
from towerkit.errors import ModelMismatchError
from towerkit.geo import RunwayFrame
from towerkit.model import PositionModel
from towerkit.positioning import Positioner, RunwayPositions, single_aircraft
from towerkit.sim.flight.fleet import known_sizes_m
from towerkit.train.checkpoint import RunConfig, load_run

#: Frame-sets per forward pass (bounds memory on a whole dataset).
BATCH_SIZE = 8192


class TorchPositioner(Positioner):
    """A loaded model with its runway frame (`frame`); camera slots are `camera_ids` (sorted)."""

    def __init__(self, model: PositionModel, config: RunConfig, batch_size: int = BATCH_SIZE) -> None:
        self.model = model.eval()
        self.config = config
        self.batch_size = batch_size
        self.frame = RunwayFrame.of(config.airport_descriptor(), config.airport.runway)
        self.camera_ids = model.camera_ids
        self.min_box_width_px = tuple(c.min_box_width_px for c in model.cameras)
        self.with_height = config.with_height
        self.trained_aircraft = single_aircraft(config.dataset.get("aircraft_type"))
        self.aircraft_sizes_m = known_sizes_m()
        self.box_scale = tuple(tuple(c.box_scale) for c in config.cameras)

    @classmethod
    def load(
        cls, run_dir: Path | str, cameras: Iterable[Camera] | None = None, airport: Airport | None = None
    ) -> "TorchPositioner":
        """Load and verify a run directory (and, when given, that it belongs to these cameras and airport)."""
        model, config = load_run(run_dir, cameras=cameras, airport=airport)
        return cls(model, config)

    def _estimate_m(self, boxes_px: np.ndarray, used: np.ndarray) -> np.ndarray:
        out = []
        with torch.inference_mode():
            for start in range(0, len(boxes_px), self.batch_size):
                stop = start + self.batch_size
                out.append(self.model.estimate_m(torch.from_numpy(boxes_px[start:stop]), torch.from_numpy(used[start:stop])))
        return torch.cat(out).numpy() if out else np.zeros((0, self.model.config.n_outputs))

    def predict_frame_sets(self, frames: FrameSets, cameras: Sequence[str] | None = None) -> RunwayPositions:
        """Predict a dataset's frame-sets (re-slotted onto this model's cameras; `cameras` limits which are used)."""
        slotted = frames.select_cameras(self.camera_ids)
        detected = slotted.detected.copy()
        if cameras is not None:
            unknown = sorted(set(cameras) - set(self.camera_ids))
            if unknown:
                raise ModelMismatchError(f"model has no camera {unknown} (its cameras: {list(self.camera_ids)})")
            detected &= np.isin(np.asarray(self.camera_ids), list(cameras))[None, :]
        return self.predict_batch(np.nan_to_num(slotted.boxes_px, nan=0.0), detected)
