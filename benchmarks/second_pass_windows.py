"""Second-pass windows and time per full tiled pass with `merge_windows` off and on (issue 14 item 4).

A 1920 x 1080 synthetic sky (towerkit.detect.synthetic) with four clusters of eight small aircraft-like objects
(birds, a formation) and ground clutter, through the contrast detector in a full tiled pass. Prints, per setting,
the boxes found, the second-pass windows opened (detector calls after the six tiles) and the median time of five
passes (also in units of the reference workload timed in the same run, benchmarks/reference.py: the machine is
shared), then how far the two settings' boxes are apart (the contrast detector's local background depends on the
window around a box, so merged windows may move a box by a fraction of a pixel).

    .venv/bin/python benchmarks/second_pass_windows.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks.*` when run as a script

from benchmarks.reference import ReferenceClock  # noqa: E402
from towerkit.detect.registry import create_detector
from towerkit.detect.synthetic import SyntheticAircraft, sky_frame
from towerkit.detect.tiling import TiledDetector, TilingConfig

CLUSTERS_PX = ((300, 250), (900, 400), (1500, 300), (700, 650))


def main() -> None:
    rng = np.random.default_rng(1)
    aircraft = [SyntheticAircraft(cx + rng.uniform(-90, 90), cy + rng.uniform(-60, 60), rng.uniform(8, 16))
                for cx, cy in CLUSTERS_PX for _ in range(8)]
    image, _ = sky_frame(aircraft=aircraft, seed=2, ground_clutter=40)
    found, clock = {}, ReferenceClock()
    clock.sample()
    for merge in (False, True):
        tiled = TiledDetector(create_detector("contrast"), TilingConfig(merge_windows=merge))
        tiled(image)  # warm-up
        seconds = []
        for _ in range(5):
            started = time.perf_counter()
            found[merge] = tiled(image)
            seconds.append(time.perf_counter() - started)
        clock.sample()
        ms = float(np.median(seconds) * 1000)
        print(f"merge_windows={merge}: {len(found[merge])} boxes, {tiled.last_windows} second-pass windows, "
              f"median {ms:.0f} ms per full pass ({clock.ratio(ms):.2f} x the reference, {clock.ms:.1f} ms)")
    a, b = (np.array(sorted(map(tuple, found[m].xywh))) for m in (False, True))
    if a.shape == b.shape:
        print(f"same number of boxes; largest coordinate difference {float(np.max(np.abs(a - b))):.2f} px")
    else:
        print(f"different numbers of boxes: {len(a)} vs {len(b)}")


if __name__ == "__main__":
    main()
