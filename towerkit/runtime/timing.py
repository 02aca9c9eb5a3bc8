"""Per-stage wall-clock times of a run (milliseconds), summarised as median / p95 / mean."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np


@dataclass
class StageTimes:
    samples: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))

    def add(self, stage: str, seconds: float) -> None:
        self.samples[stage].append(seconds * 1000.0)

    def summary(self) -> dict[str, dict[str, float]]:
        """stage -> {median_ms, p95_ms, mean_ms, n}."""
        out = {}
        for stage, values in self.samples.items():
            array = np.asarray(values)
            out[stage] = {"median_ms": float(np.median(array)), "p95_ms": float(np.percentile(array, 95)),
                          "mean_ms": float(array.mean()), "n": int(array.size)}
        return out
