"""Runtime speed on this machine: two 1920x1080 feeds end to end, and the estimator alone, on onnxruntime.

    .venv/bin/python benchmarks/runtime_speed.py [--bundle B] [--frames 300] [--work /tmp/towerkit-bench]

1. End to end (`towerkit.runtime.run_video`): two synthetic 1920x1080 mp4 clips of an aircraft on the WSSS 02L
   approach (or the clips given with --video, e.g. the demo's rendered out/demo/clip/*.mp4), decoded on reader
   threads (to grey: the contrast backend reads grey), `contrast` detector in ROI mode (full tiled passes to
   acquire, then 256-px ROI tiles), calibration graphs + estimator, runway frame -> WGS84, CSV sink.
   Target >= 72 frame-sets/s (issue 15).
2. Acquisition: the full tiled pass (six 640-px tiles + second pass, on the 6-frame mean) per camera-frame, the
   detection stage in `tiled` mode on the clip's decoded frames, as the runtime decodes them. Target <= 50 ms.
3. Cameras: the same run over 1, 2 and 4 feeds of a 4-camera bundle (wsss-cam1..3 and a copy of wsss-cam3
   moved 1 km east, `wsss-cam4`, in a descriptor root under --work): frame-sets/s and camera-frames/s per count.
4. Decode: ms per frame reading one clip to BGR and to grey (what the runtime reads for `contrast`).
5. Estimator alone: `OnnxPositioner.estimate_normalised` on batches of 256 two-camera frame-sets (both
   calibration graphs + the estimator graph), 1 and 2 onnxruntime threads. Target >= 5,000 frame-sets/s.

Every figure also comes as a ratio to a fixed reference workload timed in the same process at the start, between
the sections and at the end (benchmarks/reference.py; `reference`): the machine is shared, and the ratio moves
with towerkit rather than with the other jobs (`*_per_reference`: frame-sets per reference time; `*_ref`: a time
in reference units).

Without --bundle a bundle of an untrained paper-sized model (Linear 4-128-128-256, LSTM 256 x 2) is built first
(needs torch; weights do not change speed) with benchmarks/untrained_bundle.py, which also writes the synthetic
clips; the bundle and runtime tests use the same module. Medians over --rounds rounds after a warm-up; per-stage times are
the medians of the per-frame times of the best round. Numbers depend on what else runs on the two cores.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # `benchmarks.*` when run as a script

from benchmarks.reference import ReferenceClock  # noqa: E402


def build_random_bundle(work: Path, registry=None, camera_ids: tuple[str, ...] = ("wsss-cam1", "wsss-cam2"),
                        name: str = "paper-random") -> Path:
    from benchmarks.untrained_bundle import make_run
    from towerkit.export import build_bundle
    from towerkit.descriptors import Registry

    out = work / f"{name}.tkb"
    if not out.exists():
        run = make_run(work / f"{name}-run", registry or Registry.from_root(REPO), camera_ids=camera_ids, network={})
        build_bundle(run, out, root=registry.root if registry is not None else None)
    return out


def clips(work: Path, frames: int, registry=None, camera_ids: tuple[str, ...] = ("wsss-cam1", "wsss-cam2")
          ) -> dict[str, Path]:
    from benchmarks.untrained_bundle import approach_boxes, write_clip
    from towerkit.descriptors import Registry

    registry = registry or Registry.from_root(REPO)
    out = {}
    for i, camera_id in enumerate(camera_ids):
        path = work / f"{camera_id}-{frames}.mp4"
        if not path.exists():
            boxes = approach_boxes(registry, camera_id, frames, start_nm=8.0)
            write_clip(path, boxes[:, :2], boxes[:, 2], seed=i)
        out[camera_id] = path
    return out


def four_camera_registry(work: Path):
    """The repository's WSSS descriptors plus `wsss-cam4`: wsss-cam3 moved 1 km east (a fourth feed to time)."""
    from towerkit.descriptors import Registry

    root = work / "four-camera-root"
    if not root.exists():
        (root / "cameras" / "WSSS").mkdir(parents=True)
        shutil.copytree(REPO / "airports", root / "airports")
        for path in (REPO / "cameras" / "WSSS").glob("*.yaml"):
            shutil.copy(path, root / "cameras" / "WSSS" / path.name)
        text = (REPO / "cameras" / "WSSS" / "wsss-cam3.yaml").read_text()
        text = text.replace("id: wsss-cam3", "id: wsss-cam4").replace("lon_deg: 103.967899", "lon_deg: 103.976899")
        (root / "cameras" / "WSSS" / "wsss-cam4.yaml").write_text(text)
    return Registry.from_root(root)


def run_rounds(bundle_path: Path, videos: dict[str, Path], rounds: int, work: Path, clock: ReferenceClock) -> dict:
    """`rounds` runs after a warm-up run: frame-sets/s per round, the best round's per-stage medians."""
    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_video

    bundle = open_bundle(bundle_path)
    results = []
    for r in range(rounds + 1):
        sink = open_sink(work / "tracks.csv", bundle.manifest.output.with_height)
        summary = run_video(bundle, videos, [sink], RuntimeConfig(onnx_threads=1), notify=lambda m: None)
        if r:  # the first round warms caches and the file system
            results.append(summary)
    clock.sample()
    best = max(results, key=lambda s: s.frame_sets_per_s)
    rate = float(np.median([s.frame_sets_per_s for s in results]))
    return {
        "cameras": len(videos),
        "frame_sets_per_s_median": round(rate, 2),
        "frame_sets_per_s_per_reference": clock.rate_ratio(rate),
        "camera_frames_per_s_median": round(rate * len(videos), 2),
        "frame_sets_per_s_rounds": [round(s.frame_sets_per_s, 1) for s in results],
        "frames": best.frames, "located": best.located, "passes": best.passes,
        "stages_ms": {k: {**{m: round(v, 3) for m, v in d.items()}, "median_ref": clock.ratio(d["median_ms"])}
                      for k, d in sorted(best.stages.items())},
    }


def acquisition(videos: dict[str, Path], clock: ReferenceClock, frames: int = 20) -> dict:
    """Median ms of the full tiled pass per camera-frame: the detection stage in `tiled` mode (its 6-frame mean
    included) on one clip's frames, decoded as the runtime decodes them (grey for contrast), and on BGR frames."""
    import cv2

    from towerkit.detect.decode import grey_source
    from towerkit.detect.spec import DetectorSpec
    from towerkit.detect.stage import detection_stage

    camera_id, path = sorted(videos.items())[0]
    out = {"camera": camera_id}
    for label, grey in (("grey_decode", True), ("bgr_frames", False)):
        capture = cv2.VideoCapture(str(path))
        source = grey_source(capture) if grey else capture
        images = [source.read()[1] for _ in range(frames + 6)]
        source.release()
        stage = detection_stage(DetectorSpec(mode="tiled"), camera_id)
        for image in images[:6]:  # fill the running mean, warm up
            stage(image)
        times = []
        for image in images[6:]:
            started = time.perf_counter()
            stage(image)
            times.append(time.perf_counter() - started)
        ms = float(np.median(times) * 1000.0)
        out[label] = {"full_tiled_pass_ms_median": round(ms, 2), "full_tiled_pass_ref": clock.ratio(ms),
                      "windows": stage.tiled.last_windows, "frames": len(times)}
    clock.sample()
    return out


def decode(videos: dict[str, Path], clock: ReferenceClock, frames: int = 90) -> dict:
    """Median ms per frame of reading one clip with OpenCV: BGR frames (the decoder's colour conversion) and grey
    (`towerkit.detect.decode`: the luma plane, what the runtime reads for a grey-reading backend)."""
    import cv2

    from towerkit.detect.decode import grey_source

    path = sorted(videos.values())[0]
    out = {}
    for label, grey in (("bgr", False), ("grey", True)):
        capture = cv2.VideoCapture(str(path))
        source = grey_source(capture) if grey else capture
        times = []
        for _ in range(frames):
            started = time.perf_counter()
            ok, _ = source.read()
            if not ok:
                break
            times.append(time.perf_counter() - started)
        source.release()
        ms = float(np.median(times) * 1000.0)
        out[f"{label}_ms_per_frame_median"] = round(ms, 3)
        out[f"{label}_ref"] = clock.ratio(ms)
    clock.sample()
    return out


def camera_scaling(work: Path, frames: int, rounds: int, clock: ReferenceClock) -> list[dict]:
    """Frame-sets/s over 1, 2 and 4 feeds of one 4-camera bundle (the estimator masks the missing cameras)."""
    registry = four_camera_registry(work)
    ids = ("wsss-cam1", "wsss-cam2", "wsss-cam3", "wsss-cam4")
    bundle = build_random_bundle(work, registry, ids, name="paper-random-4cam")
    videos = clips(work, frames, registry, ids)
    out = []
    for n in (1, 2, 4):
        result = run_rounds(bundle, {c: videos[c] for c in ids[:n]}, rounds, work, clock)
        out.append({k: result[k] for k in ("cameras", "frame_sets_per_s_median", "frame_sets_per_s_per_reference",
                                           "camera_frames_per_s_median", "frame_sets_per_s_rounds", "passes")}
                   | {"detect_roi_ms_median": result["stages_ms"].get("detect[roi]", {}).get("median_ms")})
    return out


def estimator_alone(bundle_path: Path, rounds: int, clock: ReferenceClock, batch: int = 256, repeats: int = 40) -> dict:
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
        rate, latency = float(np.median(rates)), float(np.median(single) * 1000)
        out[f"{threads}_thread"] = {"batch": batch, "frame_sets_per_s_median": round(rate, 1),
                                    "frame_sets_per_s_per_reference": clock.rate_ratio(rate),
                                    "batch1_latency_ms_median": round(latency, 4), "batch1_latency_ref": clock.ratio(latency)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", type=Path, help="bundle to time (default: an untrained paper-sized one)")
    parser.add_argument("--frames", type=int, default=300, help="frames per synthetic clip")
    parser.add_argument("--video", action="append", default=[], metavar="CAM=PATH",
                        help="time these clips instead of synthetic ones (e.g. the demo's rendered clip)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--no-scaling", action="store_true", help="skip the 1 / 2 / 4 camera runs")
    parser.add_argument("--work", type=Path, default=Path("/tmp/towerkit-bench"))
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    bundle = args.bundle or build_random_bundle(args.work)
    videos = dict(item.split("=", 1) for item in args.video) if args.video else clips(args.work, args.frames)
    clock = ReferenceClock()
    clock.sample()
    results = {
        "machine": {"cpus": os.cpu_count(), "load_average_1min_at_start": os.getloadavg()[0],
                    "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())},
        "bundle": str(bundle), "videos": {k: str(v) for k, v in videos.items()},
        "end_to_end_two_1080p_feeds_contrast_roi": run_rounds(bundle, videos, args.rounds, args.work, clock),
        "acquisition_full_tiled_pass": acquisition(videos, clock),
        "decode_1080p": decode(videos, clock),
    }
    if not args.no_scaling:
        results["cameras_1_2_4"] = camera_scaling(args.work, args.frames, args.rounds, clock)
    results["estimator_alone_onnxruntime"] = estimator_alone(bundle, args.rounds, clock)
    clock.sample()
    results["machine"]["load_average_1min_at_end"] = os.getloadavg()[0]
    results["reference"] = clock.summary()
    text = json.dumps(results, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
