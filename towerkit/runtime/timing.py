"""Per-stage wall-clock times of a run (milliseconds), summarised as median / p95 / mean in constant memory.

Why a histogram: a tower runs for days (2.6 M frame-sets a day at 30 fps); keeping every sample grew the process
by hundreds of MB a day. Each stage keeps a count per logarithmic bin (1 % wide, 1 us .. 1000 s) plus exact
count, sum, min and max, so quantiles are within 1 % of the exact ones and memory never grows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

_LOW_MS = 1e-3
_HIGH_MS = 1e6
_RATIO = 1.01
_BINS = int(math.ceil(math.log(_HIGH_MS / _LOW_MS) / math.log(_RATIO))) + 1
_LOG_RATIO = math.log(_RATIO)


@dataclass
class StageStats:
    """One stage's running statistics (milliseconds)."""

    counts: np.ndarray = field(default_factory=lambda: np.zeros(_BINS, np.int64))
    n: int = 0
    total_ms: float = 0.0
    min_ms: float = math.inf
    max_ms: float = 0.0

    def add(self, ms: float) -> None:
        if not math.isfinite(ms):
            return
        ms = max(ms, 0.0)
        index = 0 if ms <= _LOW_MS else min(_BINS - 1, int(math.log(ms / _LOW_MS) / _LOG_RATIO) + 1)
        self.counts[index] += 1
        self.n += 1
        self.total_ms += ms
        self.min_ms = min(self.min_ms, ms)
        self.max_ms = max(self.max_ms, ms)

    def quantile(self, q: float) -> float:
        """The q-quantile (0..1), at the geometric centre of its bin, clipped to the observed min..max."""
        if self.n == 0:
            return math.nan
        rank = q * (self.n - 1)
        index = int(np.searchsorted(np.cumsum(self.counts), rank + 1, side="left"))
        value = _LOW_MS if index == 0 else _LOW_MS * _RATIO ** (index - 0.5)
        return float(min(max(value, self.min_ms), self.max_ms))


@dataclass
class StageTimes:
    """stage name -> StageStats; `add` takes seconds."""

    stages: dict[str, StageStats] = field(default_factory=dict)

    def add(self, stage: str, seconds: float) -> None:
        stats = self.stages.get(stage)
        if stats is None:
            stats = self.stages[stage] = StageStats()
        stats.add(seconds * 1000.0)

    def summary(self) -> dict[str, dict[str, float]]:
        """stage -> {median_ms, p95_ms, mean_ms, n}."""
        return {stage: {"median_ms": s.quantile(0.5), "p95_ms": s.quantile(0.95), "mean_ms": s.total_ms / s.n,
                        "n": s.n} for stage, s in self.stages.items() if s.n}
