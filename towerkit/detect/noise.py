"""Detector error model (docs/CONVENTIONS.md section 6): what a real detector does to a true box.

It belongs with detection: the `oracle` backend reports true boxes through it, and the simulator
(`towerkit.sim.observation.dataset`) and the evaluation's robustness runs draw their detections from it.

Default: centre jitter N(0, 0.5 px) per axis; width/height jitter N(0, 0.5 px + 3 %); miss probability 2 % for boxes
>= 20 px wide, rising linearly to 15 % at 4 px; no detection below 3 px or outside the image. Optional false
positives. Seeded through the caller's numpy Generator, independent per camera.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

__all__ = ["DetectorNoise", "NoiseConfig"]


class NoiseConfig(BaseModel):
    """Parameters of the box-level detector noise model."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    centre_sigma_px: Annotated[float, Field(ge=0.0)] = 0.5
    size_sigma_px: Annotated[float, Field(ge=0.0)] = 0.5
    size_sigma_frac: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.03
    miss_prob_large: Annotated[float, Field(ge=0.0, le=1.0)] = 0.02
    miss_prob_small: Annotated[float, Field(ge=0.0, le=1.0)] = 0.15
    large_width_px: Annotated[float, Field(gt=0.0)] = 20.0
    small_width_px: Annotated[float, Field(gt=0.0)] = 4.0
    min_width_px: Annotated[float, Field(ge=0.0)] = 3.0
    false_positives_per_frame: Annotated[float, Field(ge=0.0)] = 0.0

    def scaled(self, factor: float) -> "NoiseConfig":
        """The same model with all jitter multiplied by `factor` (robustness runs use x2)."""
        return self.model_copy(
            update={
                "centre_sigma_px": self.centre_sigma_px * factor,
                "size_sigma_px": self.size_sigma_px * factor,
                "size_sigma_frac": min(self.size_sigma_frac * factor, 0.5),
            }
        )


class DetectorNoise:
    """The default noise model: Gaussian box jitter and a size-dependent miss probability."""

    def __init__(self, config: NoiseConfig | None = None) -> None:
        self.config = config or NoiseConfig()

    def miss_probability(self, width_px: np.ndarray) -> np.ndarray:
        """Linear from miss_prob_small at small_width_px to miss_prob_large at large_width_px, clamped outside."""
        c = self.config
        fraction = np.clip((np.asarray(width_px, float) - c.small_width_px) / (c.large_width_px - c.small_width_px), 0.0, 1.0)
        return c.miss_prob_small + fraction * (c.miss_prob_large - c.miss_prob_small)

    def observe(
        self, true_xywh: np.ndarray, visible: np.ndarray, image_size_px: tuple[int, int], rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """True boxes (N, 4) and visibility (N,) -> (detected (N,) bool, noisy boxes (N, 4), NaN where missed).

        Random draws are made for every row whatever its visibility, so a row's noise does not depend on others'.
        """
        c = self.config
        boxes = np.asarray(true_xywh, dtype=np.float64).reshape(-1, 4)
        n = boxes.shape[0]
        centre_noise = rng.normal(0.0, 1.0, size=(n, 2)) * c.centre_sigma_px
        size_noise = rng.normal(0.0, 1.0, size=(n, 2))
        miss_draw = rng.random(n)
        sigma = c.size_sigma_px + c.size_sigma_frac * boxes[:, 2:4]
        noisy = np.empty_like(boxes)
        noisy[:, 0:2] = boxes[:, 0:2] + centre_noise
        noisy[:, 2:4] = np.maximum(boxes[:, 2:4] + size_noise * sigma, 1.0)
        width, height = image_size_px
        finite = np.all(np.isfinite(boxes), axis=1)
        inside = finite & (boxes[:, 0] >= -0.5) & (boxes[:, 0] < width - 0.5) & (boxes[:, 1] >= -0.5) & (boxes[:, 1] < height - 0.5)
        big_enough = finite & (boxes[:, 2] >= c.min_width_px)
        detected = np.asarray(visible, bool) & inside & big_enough
        detected &= miss_draw >= self.miss_probability(np.where(finite, boxes[:, 2], 0.0))
        noisy[~detected] = np.nan
        return detected, noisy

    def false_positives(self, image_size_px: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        """Spurious boxes (K, 4) for one frame: Poisson count, uniform position, small sizes."""
        count = rng.poisson(self.config.false_positives_per_frame) if self.config.false_positives_per_frame > 0 else 0
        width, height = image_size_px
        xy = rng.uniform([0, 0], [width - 1, height - 1], size=(count, 2))
        wh = rng.uniform(3.0, 12.0, size=(count, 2))
        return np.concatenate([xy, wh], axis=1)
