"""detector.json: the bundle's detection stage, a `towerkit.detect.spec.DetectorSpec` (the same model
`towerkit detect` and the runtime read), validated with the bundle's error type."""

from __future__ import annotations

from pydantic import ValidationError

from towerkit.detect.spec import DetectorSpec
from towerkit.errors import BundleError, first_validation_problem

__all__ = ["parse_detector_spec"]


def parse_detector_spec(data: bytes, where: str) -> DetectorSpec:
    """Validate detector.json bytes (BundleError naming the first bad field)."""
    try:
        return DetectorSpec.model_validate_json(data)
    except ValidationError as exc:
        raise BundleError(f"{where}: {first_validation_problem(exc)}") from None
