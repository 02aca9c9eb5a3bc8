"""The bundle's models on onnxruntime: pixel boxes of any subset of cameras -> runway-frame metres. No torch.

Shapes: B = batch of frame-sets, N = the bundle's camera slots (sorted ids), F = feature size, O = outputs.
Each camera's calibration graph runs only on the rows where that camera's view is used; other slots are passed to
the estimator as zeros with `used` False (the estimator skips them, docs/ARCHITECTURE.md). The estimator's
normalised output becomes metres in float64 with the training mean/std from the manifest, so 18 km + 1 m keeps
its metre. `predict_batch` / `predict` (towerkit.positioning.Positioner) apply the usable range first; `features`
and `estimate_normalised` run the graphs on the views given (parity checks, benchmarks).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from towerkit.bundle.manifest import OutputSpec
from towerkit.bundle.sessions import make_session
from towerkit.errors import DataError
from towerkit.positioning import Positioner


class OnnxPositioner(Positioner):
    """Calibration graphs (one per camera) and the estimator graph, run on onnxruntime."""

    def __init__(
        self,
        camera_ids: Sequence[str],
        calibration_models: Mapping[str, bytes],
        estimator_model: bytes,
        output: OutputSpec,
        threads: int = 1,
        min_box_width_px: Sequence[float] | None = None,
        trained_aircraft: str | None = None,
        aircraft_sizes_m: Mapping[str, Sequence[float]] | None = None,
        box_scale: Sequence[Sequence[float]] | None = None,
    ) -> None:
        self.camera_ids = tuple(camera_ids)
        #: The type input's table (towerkit.positioning.Positioner.size_scale), from the manifest's training block.
        self.trained_aircraft = trained_aircraft
        self.aircraft_sizes_m = {str(k): tuple(float(x) for x in v) for k, v in (aircraft_sizes_m or {}).items()}
        #: Each camera's usable range (towerkit.camera.usable), from the manifest; zeros = every view used.
        self.min_box_width_px = tuple(min_box_width_px) if min_box_width_px is not None else (0.0,) * len(self.camera_ids)
        #: Each camera's box-scale correction (towerkit.positioning.box_scale), from the manifest; None = none.
        self.box_scale = None if box_scale is None else tuple((float(w), float(h)) for w, h in box_scale)
        self.output = output
        self.with_height = output.with_height
        self._calibration = [make_session(calibration_models[c], f"calibration model of {c}", threads) for c in self.camera_ids]
        self._estimator = make_session(estimator_model, "estimator model", threads)
        self.feature_dim = int(self._estimator.get_inputs()[0].shape[2])
        self._mean = np.asarray(output.mean_m, dtype=np.float64)
        self._std = np.asarray(output.std_m, dtype=np.float64)

    @property
    def n_outputs(self) -> int:
        return len(self.output.names)

    @property
    def sessions(self) -> dict[str, Any]:
        """The onnxruntime sessions by role (for benchmarks and signature checks)."""
        return {**{f"calibration:{c}": s for c, s in zip(self.camera_ids, self._calibration)}, "estimator": self._estimator}

    def _check(self, boxes_px: np.ndarray, used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        boxes = np.asarray(boxes_px, dtype=np.float32)
        used = np.asarray(used, dtype=bool)
        n = len(self.camera_ids)
        if boxes.ndim != 3 or boxes.shape[1:] != (n, 4) or used.shape != boxes.shape[:2]:
            raise DataError(
                f"positioner input must be boxes (B, {n}, 4) and used (B, {n}) for cameras {list(self.camera_ids)}; "
                f"received {boxes.shape} and {used.shape}"
            )
        return boxes, used

    def _features(self, boxes: np.ndarray, used: np.ndarray) -> np.ndarray:
        out = np.zeros((boxes.shape[0], boxes.shape[1], self.feature_dim), dtype=np.float32)
        for i, session in enumerate(self._calibration):
            rows = np.flatnonzero(used[:, i])
            if len(rows):
                out[rows, i] = session.run(None, {"boxes_px": np.ascontiguousarray(boxes[rows, i])})[0]
        return out

    def _estimate_normalised(self, boxes: np.ndarray, used: np.ndarray) -> np.ndarray:
        result = np.full((boxes.shape[0], self.n_outputs), np.nan, dtype=np.float32)
        rows = np.flatnonzero(used.any(axis=1))
        if len(rows):
            features = self._features(boxes[rows], used[rows])
            result[rows] = self._estimator.run(None, {"features": features, "mask": used[rows]})[0]
        return result

    def features(self, boxes_px: np.ndarray, used: np.ndarray) -> np.ndarray:
        """(B, N, 4) pixel boxes, (B, N) views to use -> (B, N, F) float32 features (zeros where not used)."""
        return self._features(*self._check(boxes_px, used))

    def estimate_normalised(self, boxes_px: np.ndarray, used: np.ndarray) -> np.ndarray:
        """(B, N, 4), (B, N) views to use -> (B, O) float32 estimator output; rows without any view are NaN."""
        return self._estimate_normalised(*self._check(boxes_px, used))

    def to_metres(self, normalised: np.ndarray) -> np.ndarray:
        """(B, O) normalised -> (B, O) float64 runway-frame metres (output.names order)."""
        return np.asarray(normalised, dtype=np.float64) * self._std + self._mean

    def _estimate_m(self, boxes_px: np.ndarray, used: np.ndarray) -> np.ndarray:
        return self.to_metres(self._estimate_normalised(boxes_px, used))
