"""A fixed reference workload, timed in the same process as a benchmark, so figures can be read as ratios.

Why: this project's machine has 2 cores and is shared (a training job may run beside a benchmark), so a figure in
milliseconds says as much about the other jobs as about towerkit. The same work done by a fixed workload of the
runtime's kind (an OpenCV box filter and absdiff over a 1080p grey image, a float32 separable filter, a numpy
percentile, a little Python) slows down with the machine; a figure divided by it moves with towerkit's own
changes. `ReferenceClock.ms()` times it several times through a run (its median is the run's reference), and
`ratio` states a time in reference units (rates: frame-sets per reference time).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ReferenceClock", "reference_workload_ms"]


def _workload(image: np.ndarray, small: np.ndarray) -> float:
    import cv2

    background = cv2.blur(image, (31, 15))
    contrast = cv2.absdiff(image, background)
    response = cv2.sepFilter2D(contrast[:640, :640], cv2.CV_32F, np.full(5, 0.2, np.float32), np.ones(1, np.float32))
    total = float(np.percentile(response[::4, ::4], 99.0))
    for row in small:  # per-item Python, as the detector's candidate loop and the runtime's rows do
        total += float(row.max())
    return total


def reference_workload_ms(repeats: int = 5) -> float:
    """The median wall time (ms) of the fixed workload, after one warm-up (one thread, fixed inputs)."""
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (1080, 1920), dtype=np.uint8)
    small = rng.random((2000, 8))
    _workload(image, small)
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        _workload(image, small)
        times.append(time.perf_counter() - started)
    return float(np.median(times) * 1000.0)


@dataclass
class ReferenceClock:
    """The reference workload timed at points through a run; `ms` is the median so far."""

    samples_ms: list[float] = field(default_factory=list)

    def sample(self) -> float:
        self.samples_ms.append(reference_workload_ms())
        return self.samples_ms[-1]

    @property
    def ms(self) -> float:
        return float(np.median(self.samples_ms)) if self.samples_ms else self.sample()

    def ratio(self, ms: float) -> float:
        """A time in reference units (1.0 = as long as the reference workload)."""
        return round(ms / self.ms, 4)

    def rate_ratio(self, per_s: float) -> float:
        """A rate in events per reference time (frame-sets per reference workload)."""
        return round(per_s * self.ms / 1000.0, 4)

    def summary(self) -> dict:
        return {"reference_ms_median": round(self.ms, 3), "reference_ms_samples": [round(v, 3) for v in self.samples_ms],
                "workload": "benchmarks/reference.py (1080p box filter + absdiff, 640-px float filter, "
                            "percentile, 2,000 small numpy reductions), 1 thread"}
