"""Which boxes a bundle's model was trained on, and the warning `towerkit run` gives when it runs another detector.

Why: the model's calibration nets learn the habits of the boxes they were trained on (the simulator's noise model
draws unbiased sizes; a real detector draws its boxes a few per cent narrow or wide, and at 10 NM a pixel of width is
kilometres). The run's dataset summary records the source (`training.dataset.boxes` in the manifest: "simulated"
with its noise model, "detector" with the DetectorSpec that made them, or "detector error model": boxes drawn from
that detector's fitted errors, towerkit.detect.fitted_errors); running a different detector is allowed
but said once, before the first frame.
"""

from __future__ import annotations

from typing import Any

from towerkit.detect.spec import DetectorSpec


def training_boxes(training: dict[str, Any]) -> dict[str, Any] | None:
    """The manifest's record of the training boxes (None for bundles built before it was kept)."""
    boxes = (training.get("dataset") or {}).get("boxes")
    return boxes if isinstance(boxes, dict) else None


def detector_mismatch(training: dict[str, Any], running: DetectorSpec) -> str | None:
    """One line when `running` is not the detector the model's training boxes came from; None when it is (or the
    bundle does not say)."""
    boxes = training_boxes(training)
    if boxes is None:
        return None
    if boxes.get("source") in ("detector", "detector error model"):
        trained = DetectorSpec.model_validate(boxes.get("detector") or {})
        if (trained.backend, trained.settings, trained.camera_settings) == (
                running.backend, running.settings, running.camera_settings):
            return None
        return (f"the model was trained on boxes of the {trained.backend} detector ({boxes['source']}) with other "
                f"settings than this run's {running.backend}: positions carry the difference in box habits "
                "(docs/TRAINING.md)")
    if running.backend == "oracle":
        return None  # the oracle draws boxes through the same box-level noise model
    return (f"the model was trained on simulated boxes (the box-level noise model), not on {running.backend} detector "
            "boxes: expect the benchmark's video Table II error, not the box-level one (docs/EVALUATION.md); "
            "`towerkit camera box-scale` or `camera finetune` on a recording adapts it")


__all__ = ["detector_mismatch", "training_boxes"]
