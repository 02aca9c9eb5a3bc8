"""Runtime speed on this machine: two 1920x1080 feeds end to end, and the estimator alone, on onnxruntime.

    .venv/bin/python benchmarks/runtime_speed.py [--bundle B] [--frames 300] [--work /tmp/towerkit-bench]

1. End to end (`towerkit.runtime.run_video`): two synthetic 1920x1080 mp4 clips of an aircraft on the WSSS 02L
   approach (or the clips given with --video, e.g. the demo's rendered out/demo/clip/*.mp4), decoded on reader threads, `contrast` detector in ROI mode (full tiled passes to acquire, then
   256-px ROI tiles), calibration graphs + estimator, runway frame -> WGS84, CSV sink. Target >= 30 frame-sets/s.
2. Estimator alone: `OnnxPositioner.estimate_normalised` on batches of 256 two-camera frame-sets (both
   calibration graphs + the estimator graph), 1 and 2 onnxruntime threads. Target >= 5,000 frame-sets/s.

Without --bundle a bundle of an untrained paper-sized model (Linear 4-128-128-256, LSTM 256 x 2) is built first
(needs torch; weights do not change speed) with benchmarks/untrained_bundle.py, which also writes the synthetic
clips; the bundle and runtime tests use the same module. Medians over --rounds rounds after a warm-up; per-stage times are
the medians of the per-frame times of the best round. Numbers depend on what else runs on the two cores.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # `benchmarks.untrained_bundle` when run as a script


def build_random_bundle(work: Path) -> Path:
    from benchmarks.untrained_bundle import make_run
    from towerkit.export import build_bundle
    from towerkit.descriptors import Registry

    out = work / "paper-random.tkb"
    if not out.exists():
        run = make_run(work / "paper-random-run", Registry.from_root(REPO), network={})
        build_bundle(run, out)
    return out


def clips(work: Path, frames: int) -> dict[str, Path]:
    from benchmarks.untrained_bundle import approach_boxes, write_clip
    from towerkit.descriptors import Registry

    registry = Registry.from_root(REPO)
    out = {}
    for i, camera_id in enumerate(("wsss-cam1", "wsss-cam2")):
        path = work / f"{camera_id}-{frames}.mp4"
        if not path.exists():
            boxes = approach_boxes(registry, camera_id, frames, start_nm=8.0)
            write_clip(path, boxes[:, :2], boxes[:, 2], seed=i)
        out[camera_id] = path
    return out


def end_to_end(bundle_path: Path, videos: dict[str, Path], rounds: int, work: Path) -> dict:
    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_video

    bundle = open_bundle(bundle_path)
    results = []
    for r in range(rounds + 1):
        sink = open_sink(work / "tracks.csv", bundle.manifest.output.with_height)
        summary = run_video(bundle, videos, [sink], RuntimeConfig(onnx_threads=1), notify=lambda m: None)
        if r:  # the first round warms caches and the file system
            results.append(summary)
    best = max(results, key=lambda s: s.frame_sets_per_s)
    return {
        "frame_sets_per_s_median": float(np.median([s.frame_sets_per_s for s in results])),
        "frame_sets_per_s_rounds": [round(s.frame_sets_per_s, 1) for s in results],
        "frames": best.frames, "located": best.located, "passes": best.passes,
        "stages_ms": {k: {m: round(v, 3) for m, v in d.items()} for k, d in sorted(best.stages.items())},
    }


def estimator_alone(bundle_path: Path, rounds: int, batch: int = 256, repeats: int = 40) -> dict:
    from towerkit.bundle import open_bundle

    bundle = open_bundle(bundle_path)
    smoke = bundle.manifest.smoke
    base = np.asarray(smoke.boxes_px, np.float32)
    rng = np.random.default_rng(0)
    boxes = base[rng.integers(0, len(base), batch)] + rng.normal(0, 0.5, (batch, base.shape[1], 4)).astype(np.float32)
    boxes[..., 2:] = np.abs(boxes[..., 2:]) + 1.0
    mask = np.ones(boxes.shape[:2], bool)
    out = {}
    for threads in (1, 2):
        positioner = bundle.positioner(threads)
        positioner.estimate_normalised(boxes, mask)
        rates, single = [], []
        for _ in range(rounds):
            started = time.perf_counter()
            for _ in range(repeats):
                positioner.estimate_normalised(boxes, mask)
            rates.append(batch * repeats / (time.perf_counter() - started))
            for _ in range(200):
                t0 = time.perf_counter()
                positioner.estimate_normalised(boxes[:1], mask[:1])
                single.append(time.perf_counter() - t0)
        out[f"{threads}_thread"] = {"batch": batch, "frame_sets_per_s_median": float(np.median(rates)),
                                    "batch1_latency_ms_median": float(np.median(single) * 1000)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", type=Path, help="bundle to time (default: an untrained paper-sized one)")
    parser.add_argument("--frames", type=int, default=300, help="frames per synthetic clip")
    parser.add_argument("--video", action="append", default=[], metavar="CAM=PATH",
                        help="time these clips instead of synthetic ones (e.g. the demo's rendered clip)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--work", type=Path, default=Path("/tmp/towerkit-bench"))
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    bundle = args.bundle or build_random_bundle(args.work)
    videos = dict(item.split("=", 1) for item in args.video) if args.video else clips(args.work, args.frames)
    results = {
        "machine": {"cpus": os.cpu_count(), "load_average_1min_at_start": os.getloadavg()[0]},
        "bundle": str(bundle), "videos": {k: str(v) for k, v in videos.items()},
        "end_to_end_two_1080p_feeds_contrast_roi": end_to_end(bundle, videos, args.rounds, args.work),
        "estimator_alone_onnxruntime": estimator_alone(bundle, args.rounds),
    }
    results["machine"]["load_average_1min_at_end"] = os.getloadavg()[0]
    text = json.dumps(results, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
