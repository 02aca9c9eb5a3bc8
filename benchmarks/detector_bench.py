"""Detection benchmark on rendered clips: accuracy per time of day and distance bin, and speed per frame.

Not a unit test (minutes of CPU) and not part of the library (it needs the simulator): run it by hand from the
repository root when a detector or the renderer changes.

    .venv/bin/python benchmarks/detector_bench.py live   [--codec raw|jpeg95] [--setting k=v ...] [--mode tiled]
                                                         [--seed 20261216] [--sizes-out DIR]
    .venv/bin/python benchmarks/detector_bench.py render --out runs/detect-clips [--video mp4v|mjpg|ffv1]
    .venv/bin/python benchmarks/detector_bench.py score  --clips runs/detect-clips [--setting k=v ...] [--mode tiled]
    .venv/bin/python benchmarks/detector_bench.py speed  [--times 12:00]

Every command flies the benchmark's five test scenarios (docs/CONVENTIONS.md section 6: WSSS 02L, B737-800, one per
time of day, `scenario_grid(25, seed)`), keeps every `every`-th frame between 10 and 2 NM to touchdown and renders
each with the simulator's renderer (`towerkit.sim`); detection runs through the one detection stage
(`towerkit.detect.stage`), as `towerkit detect` and the runtime run it. `live` detects on the frames as rendered
(`raw`) or after a JPEG round trip (`jpeg95`), without files. `render` writes 5 times x 2 cameras as
`<HHMM>/<camera_id>.mp4` (the renderer's video formats: mp4v, the default, or mjpg / ffv1) and `<HHMM>/truth.csv`
(the detect-eval schema, frames renumbered from 0, the source frame in `src_frame`). `live --sizes-out DIR` also
writes the size bias of the box the stage chose for the aircraft (what the runtime positions from) per time of
day and distance bin, cameras pooled, and per bin over every time: median and mean of detected - true width and
height, MAD, IQR and the bias relative to the true size (`towerkit.detect.box_errors`; DIR/size_bias.json with the
command's settings, DIR/size_bias.md, also printed). `--seed` picks the scenarios: 0, the development seed
(default: choices are made on it), or 20261216, the master seed (held out). `score` runs a detector over
every clip and prints recall, centre error and false detections per time of day and camera; `speed` times the full
tiled pass, the ROI pass and the whole-frame pass on rendered frames.

Measured 2026-12-13 (contrast defaults: tiles, running mean of 6 frames, growth, lights lift, size offset; both
WSSS cameras pooled, 2 shared cores). recall 10-2 NM / median centre error px / false detections per 100 frames /
median width error px (detected - true):

    python benchmarks/detector_bench.py live --every 50 --mode roi      # the runtime's configuration
    frames            06:00              08:00              12:00              17:00              18:00
    roi, mean of 6    1.000/0.42/0/-2.2  0.991/0.79/0/-0.4  0.963/0.70/0/-1.0  1.000/0.79/0/+0.7  1.000/0.73/0/+1.3
    tiled, mean of 6  1.000/0.46/0/-1.9  0.991/0.80/0/-0.7  0.959/0.70/0/-1.0  1.000/0.79/0/+0.6  1.000/0.73/0/+1.0
    before: HEAD,     1.000/1.27/0/-4.8  0.991/0.79/0/-3.1  0.950/0.70/0/-3.4  1.000/0.77/0/-2.0  1.000/0.73/0/-0.8
     tiled, mean of 4

(`--mode tiled` for the second row; the third is the previous detector with `--temporal 4`.) Width error per
bin (2-4 / 4-6 / 6-8 / 8-10 NM), roi: 06:00 -6.4/-4.2/-1.2/+0.5, 08:00 +3.1/-0.1/-2.6/-0.7, 12:00 -2.1/-2.2/-0.7/-0.6,
17:00 +3.4/+0.5/-0.5/+0.7, 18:00 +3.8/+2.4/0.0/+0.4; height error -0.7..+0.1 px per time (+0.5..+1.3 at 8-10 NM,
-0.4..-2.4 at 2-4 NM). Per camera, noon: cam1 0.982, cam2 0.945 (cam2's (8,10] 0.81): the misses are at 8-10 NM,
where the aircraft is a few grey levels against the sky (k_sigma 6 or a mean of 8 frames do not find more). At
06:00 only the landing lights show; `lights_lift` moves such boxes up to where the aircraft's box has its centre
(1.27 -> 0.42 px), but the lights span less than the wings (-4..-6 px at 2-6 NM). Speed (`speed --times 06:00
12:00 18:00`, one OpenCV thread, 1920 x 1080, cores shared with a training job): full tiled pass 14-18 ms, ROI
pass 1.0-1.5 ms, running mean 2.2-3.7 ms (one reading of 6.2 ms under load), so ROI + mean 3.4-4.9 ms per
camera; whole frame 8-12 ms.

`--mode roi` runs the runtime's stage: since one stage serves `towerkit detect`, this benchmark and the runtime
(2026-12-16), the ROI follows the chosen aircraft only (before, this benchmark looked around every box of the
previous frame); `live --every 200 --times 08:00 17:00 18:00 --mode roi` gives the same accuracy table as before it,
to the last digit, and the same boxes as before on 38 ROI-scored frames at 06:00 and 12:00 (`--every 600`).

MJPG clips (`render --out DIR --video mjpg --every 50`, then `score --clips DIR --mode tiled --setting
temporal_frames=1`: every 50th frame, so single frames, no running mean), recall / centre px / false per 100 /
width px, cam1 and cam2: 06:00 1.00/0.54/7.7/-4.6, 1.00/0.44/3.8/-1.6; 08:00 0.96/0.96/0.9/-1.2, 0.80/0.98/0/-1.4;
12:00 0.90/1.11/0.9/-1.1, 0.65/1.09/0/-1.2; 17:00 1.00/1.03/0/+0.4, 0.96/0.87/0/-0.1; 18:00 0.99/0.92/0/+0.3,
0.99/0.83/0/+0.6. The previous detector on the same files: the same recall and false detections (the dawn ones
are JPEG blocks in the high-gain noise), centre 1.41 / 1.22 px at 06:00, widths -6.6 .. -1.5 px.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks.*` when run as a script

from benchmarks.reference import reference_workload_ms  # noqa: E402

CAMERAS = ("wsss-cam1", "wsss-cam2")


@dataclass(frozen=True)
class Stream:
    """One camera of one benchmark scenario: the sampled source frames, their truth, and a frame renderer."""

    time_of_day: str
    camera_id: str
    truth: pd.DataFrame  # the detect-eval truth schema, frames renumbered from 0, source frame in src_frame
    frames: Callable[[], Iterator[list[np.ndarray]]]  # per truth row, the `burst` frames ending at it (BGR)


def benchmark_streams(times: Sequence[str] | None = None, camera_ids: Sequence[str] = CAMERAS, every: int = 15,
                      near_nm: float = 2.0, far_nm: float = 10.0, master_seed: int = 0, burst: int = 1
                      ) -> Iterator[Stream]:
    """The benchmark's test scenarios (one per time of day), each camera a `Stream` of every `every`-th frame
    with near_nm < distance to touchdown <= far_nm, each with the `burst` - 1 consecutive frames before it (for
    detectors that integrate over time). Frames are rendered on demand (~10 ms each)."""
    from towerkit.camera import CameraModel
    from towerkit.descriptors import Registry
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.rendering.frame import FrameRenderer, Pose
    from towerkit.sim.rendering.look import aircraft_look
    from towerkit.sim.observation.observe import camera_poses, observe_boxes
    from towerkit.sim.rendering.render import RenderConfig, camera_background
    from towerkit.sim.flight.scenarios import PAPER_TIMES_OF_DAY, scenario_grid, trajectory_rng
    from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach

    registry = Registry.default()
    airport = registry.airport("WSSS")
    config, approach = RenderConfig(), ApproachConfig()
    aircraft = aircraft_type(approach.aircraft)
    look = aircraft_look(aircraft)
    tests = {s.time_of_day: s for s in scenario_grid(25, master_seed) if s.split == "test"}
    for time_of_day in tuple(times or PAPER_TIMES_OF_DAY):
        spec = tests[time_of_day]
        trajectory = simulate_approach(airport, "02L", approach, trajectory_rng(spec.seed))
        keep = np.flatnonzero((trajectory.dtt_nm > near_nm) & (trajectory.dtt_nm <= far_nm))[::every]
        for camera_id in camera_ids:
            camera = CameraModel.from_descriptor(registry.camera(camera_id), airport)
            renderer = FrameRenderer(camera, look, camera_background(camera, time_of_day, config),
                                     visibility_m=config.visibility_m, supersample=config.supersample,
                                     lights=config.lights, noise_rng=np.random.default_rng([spec.seed, 1]))
            centres, rotations = camera_poses(trajectory, camera)
            boxes, visible = observe_boxes(trajectory, camera, aircraft)
            truth = pd.DataFrame({
                "frame": np.arange(len(keep)), "src_frame": keep, "camera_id": camera_id,
                "dtt_nm": trajectory.dtt_nm[keep], "visible": visible[keep].astype(int),
                "true_x_px": boxes[keep, 0], "true_y_px": boxes[keep, 1],
                "true_w_px": boxes[keep, 2], "true_h_px": boxes[keep, 3],
            })

            def frames(renderer=renderer, centres=centres, rotations=rotations, seed=spec.seed
                       ) -> Iterator[list[np.ndarray]]:
                for k in keep:
                    yield [renderer.render(Pose(centres[j], rotations[j]), np.random.default_rng([seed, int(j)]))
                           for j in range(max(int(k) - burst + 1, 0), int(k) + 1)]

            yield Stream(time_of_day, camera_id, truth, frames)


def render_clips(out_dir: Path, times: Sequence[str] | None = None, every: int = 15, video: str = "mp4v"
                 ) -> list[Path]:
    """Write every benchmark stream as `<HHMM>/<camera_id>.<suffix>` in the renderer's `video` format (mp4v,
    mjpg or ffv1, see `towerkit.sim.rendering.video`) plus `<HHMM>/truth.csv`."""
    from towerkit.detect.io import write_csv_atomic
    from towerkit.sim.rendering.video import AtomicVideoWriter, video_format

    suffix = video_format(video).suffix
    truths: dict[Path, list[pd.DataFrame]] = {}
    for stream in benchmark_streams(times, every=every):
        folder = Path(out_dir) / stream.time_of_day.replace(":", "")
        folder.mkdir(parents=True, exist_ok=True)
        first = next(stream.frames())[-1]
        with AtomicVideoWriter(folder / f"{stream.camera_id}{suffix}", 30.0, (first.shape[1], first.shape[0]),
                               video) as writer:
            for burst in stream.frames():
                writer.write(burst[-1])
        truths.setdefault(folder, []).append(stream.truth)
        print(f"rendered {folder.name}/{stream.camera_id}{suffix} ({len(stream.truth)} frames)", flush=True)
    for folder, tables in truths.items():
        write_csv_atomic(pd.concat(tables, ignore_index=True), folder / "truth.csv", float_format="%.6f")
    return sorted(truths)


def _transcode(frame: np.ndarray, codec: str) -> np.ndarray:
    import cv2

    if codec == "raw":
        return frame
    quality = int(codec.removeprefix("jpeg") or 95)  # OpenCV's MJPG writer encodes at JPEG quality 95
    return cv2.imdecode(cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, quality])[1], cv2.IMREAD_COLOR)


def score_live(times: Sequence[str] | None = None, every: int = 15, codec: str = "raw", detector: str = "contrast",
               settings: dict[str, Any] | None = None, mode: str = "auto", temporal: int | None = None,
               seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Render, (optionally) JPEG-compress and detect every benchmark stream of the scenarios of `seed` without
    files; with `temporal` > 1 (None: what the backend's info asks for, as the CLI and the runtime do) the stage
    runs on the running mean over each scored frame and the 2 x temporal - 1 consecutive frames before it (a fresh
    stage per scored frame). Returns one row per (time, camera), the per-bin table of every stream pooled per time
    of day, and the size errors of the box the stage chose for the aircraft (`towerkit.detect.box_errors`, one
    row per scored frame where it is the aircraft, with `time`)."""
    from towerkit.detect.box_errors import box_size_errors
    from towerkit.detect.io import detections_frame
    from towerkit.detect.scores import score_detections
    from towerkit.detect.registry import create_detector
    from towerkit.detect.spec import DetectorSpec
    from towerkit.detect.stage import DetectionStage, temporal_frames_for

    rows, pooled, sizes = [], {}, []
    spec = DetectorSpec(backend=detector, settings=settings or {}, mode=mode, temporal_frames=temporal)
    temporal = temporal_frames_for(create_detector(detector, **spec.settings), temporal)
    burst = 1 if temporal <= 1 else 2 * temporal  # long enough for the running mean to settle
    for stream in benchmark_streams(times, every=every, burst=burst, master_seed=seed):
        backend = create_detector(detector, **spec.settings)
        found, chosen, busy = [], [], 0.0
        for i, burst in enumerate(stream.frames()):
            stage = DetectionStage(backend, spec)
            for frame in burst[:-1]:  # the frames before the scored one, into the running mean
                stage(_transcode(frame, codec))
            frame = _transcode(burst[-1], codec)
            start = time.perf_counter()
            result = stage(frame)
            busy += time.perf_counter() - start
            found.append((i, i / 30.0, stream.camera_id, result.detections))
            chosen.append(np.full(4, np.nan) if result.chosen is None else result.chosen_xywh)
        dets = detections_frame(found)
        truth = stream.truth.assign(visible=stream.truth["visible"].astype(bool))
        sizes.append(box_size_errors(truth, np.array(chosen)).assign(time=stream.time_of_day))
        rows.append(_row(stream.time_of_day, stream.camera_id, score_detections(dets, truth).table,
                         1000 * busy / max(len(found), 1)))
        pooled.setdefault(stream.time_of_day, []).append((dets, truth))
    per_time = []
    for time_of_day, parts in pooled.items():
        dets = pd.concat([d for d, _ in parts], ignore_index=True)
        truth = pd.concat([t for _, t in parts], ignore_index=True)
        per_time.append(score_detections(dets, truth).table.assign(time=time_of_day))
    return pd.DataFrame(rows), pd.concat(per_time, ignore_index=True), pd.concat(sizes, ignore_index=True)


def write_size_bias(errors: pd.DataFrame, out_dir: Path, meta: dict[str, Any]) -> pd.DataFrame:
    """The size-bias table (per time of day and bin, cameras pooled; and per bin over every time) of `score_live`'s
    size errors, written as `size_bias.json` (with `meta`: the command's settings) and `size_bias.md`."""
    from towerkit.detect.box_errors import size_bias_markdown, size_bias_table
    from towerkit.files import write_json_atomic, write_text_atomic

    per_time = size_bias_table(errors, ("time",))
    pooled = size_bias_table(errors.assign(time="all"), ("time",))
    table = pd.concat([per_time, pooled], ignore_index=True)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    records = [{k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items()}
               for r in table.to_dict("records")]
    write_json_atomic(out_dir / "size_bias.json", {"meta": meta, "rows": records})
    write_text_atomic(out_dir / "size_bias.md", f"Width and height bias of the chosen box (detected - true), "
                      f"cameras pooled: `{meta.get('command', '')}`\n\n" + size_bias_markdown(table))
    return table


def _row(time_of_day: str, camera_id: str, table: pd.DataFrame, ms_per_frame: float) -> dict[str, Any]:
    row: dict[str, Any] = {"time": time_of_day, "camera": camera_id}
    row.update({f"recall {r.bin_nm}": r.recall for r in table.itertuples() if r.bin_nm != "all"})
    total = table[table["bin_nm"] == "all"].iloc[0]
    row.update(recall=total["recall"], centre_med_px=total["centre_err_median_px"],
               centre_p95_px=total["centre_err_p95_px"], w_err_med_px=total["w_err_median_px"],
               h_err_med_px=total["h_err_median_px"], false_per_100=total["false_per_100_frames"],
               frames=int(total["frames"]), ms_per_frame=ms_per_frame)
    return row


def score_clips(clip_dir: Path, detector: str = "contrast", settings: dict[str, Any] | None = None,
                mode: str = "auto") -> pd.DataFrame:
    """Detect on every clip under `clip_dir` and score it; one row per (time, camera) with the "all" bin's
    figures plus recall per distance bin."""
    from towerkit.detect.io import read_detections_csv, read_truth_csv
    from towerkit.detect.scores import score_detections
    from towerkit.detect.run import detect_video
    from towerkit.detect.spec import DetectorSpec

    spec = DetectorSpec(backend=detector, settings=settings or {}, mode=mode)
    rows = []
    for folder in sorted(p for p in Path(clip_dir).iterdir() if (p / "truth.csv").is_file()):
        for video in sorted(p for p in folder.iterdir() if p.suffix in (".mp4", ".avi", ".mkv")):
            camera_id = video.stem
            out = folder / f"detections-{camera_id}.csv"
            run = detect_video(video, camera_id, spec, out)
            truth = read_truth_csv(folder / "truth.csv", camera_id)
            table = score_detections(read_detections_csv(out), truth).table
            rows.append(_row(f"{folder.name[:2]}:{folder.name[2:]}", camera_id, table, run.ms_per_frame))
    return pd.DataFrame(rows)


def time_passes(frame: np.ndarray, detector: str = "contrast", settings: dict[str, Any] | None = None,
                rounds: int = 3, repeats: int = 20) -> dict[str, float]:
    """Median ms per frame of the full tiled pass, the ROI pass (after acquisition), the whole-frame pass and
    the running mean of frames the backend asks for over the whole frame (`temporal_ms`, 0 when none: what a full
    pass adds; an ROI pass averages only its window), each the median over `rounds` of the mean of `repeats` calls,
    after a warm-up. The ROI pass is the detection stage's (mode roi, without its running mean)."""
    from towerkit.detect.registry import create_detector
    from towerkit.detect.spec import DetectorSpec
    from towerkit.detect.stage import DetectionStage, temporal_frames_for
    from towerkit.detect.temporal import RunningMean
    from towerkit.detect.tiling import TiledDetector

    backend = create_detector(detector, **(settings or {}))
    frames = temporal_frames_for(backend, None)
    mean = RunningMean(frames, grey=backend.info.accepts_grey) if frames > 1 else None  # the whole frame's mean
    tiled = TiledDetector(backend)
    tracker = DetectionStage(backend, DetectorSpec(backend=detector, mode="roi", temporal_frames=1))
    tracker(frame)

    def median_ms(call) -> float:
        call(frame)
        means = []
        for _ in range(rounds):
            start = time.perf_counter()
            for _ in range(repeats):
                call(frame)
            means.append(1000 * (time.perf_counter() - start) / repeats)
        return float(np.median(means))

    result = {"full_tiled_ms": median_ms(tiled), "roi_ms": median_ms(tracker), "whole_frame_ms": median_ms(backend),
              "temporal_ms": median_ms(mean) if mean is not None else 0.0}
    result["roi_pass"] = float(tracker.last_pass == "roi")
    return result


def _main(argv: Sequence[str] | None = None) -> None:
    from towerkit.detect.settings import parse_settings

    parser = argparse.ArgumentParser(prog="python benchmarks/detector_bench.py", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    render = sub.add_parser("render", help="write the benchmark clips (videos + truth.csv)")
    render.add_argument("--out", type=Path, required=True)
    render.add_argument("--video", default="mp4v", help="mp4v (the renderer's default), mjpg or ffv1")
    live = sub.add_parser("live", help="render and detect without files (codec raw or jpegQ)")
    live.add_argument("--codec", default="raw")
    live.add_argument("--temporal", type=int, default=None,
                      help="detect on the mean of N consecutive frames (default: the backend's, 6 for contrast)")
    live.add_argument("--seed", type=int, default=0,
                      help="scenario seed: 0 (development, the default) or 20261216 (master, held out)")
    live.add_argument("--sizes-out", type=Path, default=None,
                      help="write the chosen box's width/height bias per time and bin (size_bias.json, .md) here")
    score = sub.add_parser("score", help="detect on the clips written by render")
    score.add_argument("--clips", type=Path, required=True)
    speed = sub.add_parser("speed", help="time the full tiled pass, the ROI pass and the whole-frame pass")
    speed.add_argument("--times", nargs="*", default=["12:00"])
    for p in (render, live):
        p.add_argument("--every", type=int, default=15)
        p.add_argument("--times", nargs="*", default=None)
    for p in (live, score, speed):
        p.add_argument("--detector", default="contrast")
        p.add_argument("--setting", action="append", default=[])
        p.add_argument("--mode", default="auto")
    args = parser.parse_args(argv)
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 30)
    show = {"index": False, "float_format": lambda v: f"{v:.3f}"}
    if args.command == "render":
        render_clips(args.out, args.times, every=args.every, video=args.video)
    elif args.command == "live":
        streams, bins, sizes = score_live(args.times, args.every, args.codec, args.detector,
                                          parse_settings(args.setting), args.mode, args.temporal, args.seed)
        print(streams.to_string(**show))
        print(bins[["time", "bin_nm", "frames", "visible", "found", "recall", "centre_err_median_px",
                    "centre_err_p95_px", "w_err_median_px", "h_err_median_px", "false_per_100_frames"]]
              .to_string(**show))
        if args.sizes_out is not None:
            from towerkit.detect.box_errors import size_bias_markdown

            meta = {"command": "python benchmarks/detector_bench.py " + " ".join(argv or sys.argv[1:]),
                    "seed": args.seed, "every": args.every, "mode": args.mode, "codec": args.codec,
                    "detector": args.detector, "settings": parse_settings(args.setting), "date": time.strftime("%Y-%m-%d")}
            print(size_bias_markdown(write_size_bias(sizes, args.sizes_out, meta)))
    elif args.command == "score":
        print(score_clips(args.clips, args.detector, parse_settings(args.setting), args.mode).to_string(**show))
    else:
        for stream in benchmark_streams(args.times, every=100):
            frames = [burst[-1] for burst in stream.frames()]
            timing = time_passes(frames[len(frames) // 2], args.detector, parse_settings(args.setting))
            reference = reference_workload_ms()  # the machine is shared: each time also in reference units
            timing.update({f"{k}_ref": v / reference for k, v in timing.items() if k.endswith("_ms")})
            print(stream.time_of_day, stream.camera_id, {k: round(v, 2) for k, v in timing.items()},
                  f"(reference {reference:.1f} ms, benchmarks/reference.py)", flush=True)


if __name__ == "__main__":
    _main()
