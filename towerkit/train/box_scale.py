"""A run directory with a per-camera box-scale correction (towerkit.positioning.box_scale): the parent's weights,
bit for bit, and its config.json with each camera's (width, height) factors and a lineage entry saying where they
were fitted. Nothing is trained; `bundle build` carries the factors into the bundle's manifest."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from pydantic import ValidationError

from towerkit.errors import DataError, ModelMismatchError, first_validation_problem
from towerkit.train.checkpoint import RunConfig, load_run, run_cameras, save_run


def write_box_scale_run(run_dir: Path | str, factors: Mapping[str, tuple[float, float]], out_run_dir: Path | str,
                        note: str) -> RunConfig:
    """Write `out_run_dir`: `run_dir`'s model with `factors` (camera id -> (width, height)) replacing its cameras'
    box-scale correction; cameras not named keep theirs. Refuses writing over the parent run."""
    run_dir, out = Path(run_dir), Path(out_run_dir)
    if out.resolve() == run_dir.resolve():
        raise DataError(f"--out {out}: is the model's own run directory; write the corrected run to a new directory")
    model, config = load_run(run_dir)
    unknown = sorted(set(factors) - set(config.camera_ids))
    if unknown:
        raise ModelMismatchError(f"{run_dir}: model has no camera {unknown} (its cameras: {list(config.camera_ids)})")
    cameras = tuple(c.model_copy(update={"box_scale": tuple(factors[c.id])}) if c.id in factors else c
                    for c in config.cameras)
    try:
        cameras = tuple(type(c).model_validate(c.model_dump()) for c in cameras)  # range-checks the factors
    except ValidationError as exc:
        raise DataError(f"box-scale factors {dict(factors)}: {first_validation_problem(exc)}") from None
    updated = config.model_copy(update={"cameras": cameras, "lineage": (*config.lineage, note)})
    return save_run(out, model, updated, run_cameras(run_dir).values())
