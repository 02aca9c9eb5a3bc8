"""Memory of a 24-hour run: replay 2.6 M frame-sets (24 h at 30 fps) of a generated detections CSV through
`towerkit.runtime.run_detections` and print the process RSS every 100 k frame-sets.

    .venv/bin/python benchmarks/replay_rss.py [--frames 2592000] [--every 100000] [--work /tmp/towerkit-rss]

The CSV has both WSSS paper cameras, one box each per frame (the nominal approach as each camera sees it, a
10-minute approach repeated), written once to --work. The run is the real runtime: a bundle of a small untrained
model (built first; needs torch), the streamed CSV reader, the ONNX models, the approach volume, the track filter
and a CSV sink (deleted at the end unless --keep-output). Pass: the RSS at the end is within 10 % of its value
after the first hour (108 k frame-sets). Takes a while (about 0.5 ms a frame-set on a shared 2-core machine).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

FPS = 30.0
HOUR_FRAMES = int(3600 * FPS)


def rss_mb() -> float:
    """Resident set size of this process now (Linux /proc), MB."""
    with open("/proc/self/statm") as handle:
        pages = int(handle.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def build_bundle(work: Path) -> Path:
    """The bundle, built in a child process: torch must not sit in the measured process (the runtime has none)."""
    import subprocess

    out = work / "small-random.tkb"
    if not out.exists():
        code = ("import sys; sys.path.insert(0, sys.argv[1]); from pathlib import Path; "
                "from benchmarks.untrained_bundle import make_run; from towerkit.export import build_bundle; "
                "from towerkit.descriptors import Registry; w = Path(sys.argv[2]); "
                "build_bundle(make_run(w / 'small-random-run', Registry.from_root(Path(sys.argv[1]))), w / 'small-random.tkb')")
        subprocess.run([sys.executable, "-c", code, str(REPO), str(work)], check=True)
    return out


def write_csv(path: Path, frames: int) -> Path:
    """Boxes of both cameras for `frames` frames (streamed to disk, a 10-minute approach repeated)."""
    from benchmarks.untrained_bundle import approach_boxes
    from towerkit.descriptors import Registry

    if path.exists() and path.stat().st_size > 0 and path.name.endswith(f"-{frames}.csv"):
        return path
    registry = Registry.from_root(REPO)
    period = int(600 * FPS)
    boxes = {c: approach_boxes(registry, c, period, start_nm=9.0) for c in ("wsss-cam1", "wsss-cam2")}
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w") as handle:
        handle.write("frame,t_s,camera_id,x_px,y_px,w_px,h_px,score\n")
        for start in range(0, frames, period):
            lines = []
            for k in range(min(period, frames - start)):
                frame = start + k
                for camera_id, table in boxes.items():
                    x, y, w, h = table[k]
                    lines.append(f"{frame},{frame / FPS:.4f},{camera_id},{x:.3f},{y:.3f},{w:.3f},{h:.3f},0.9\n")
            handle.write("".join(lines))
    os.replace(tmp, path)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=24 * HOUR_FRAMES)
    parser.add_argument("--every", type=int, default=100_000)
    parser.add_argument("--work", type=Path, default=Path("/tmp/towerkit-rss"))
    parser.add_argument("--keep-output", action="store_true")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)

    from towerkit.bundle import open_bundle
    from towerkit.runtime import RuntimeConfig, open_sink, run_detections

    bundle = open_bundle(build_bundle(args.work))
    print("torch loaded:", "torch" in sys.modules, flush=True)
    started = time.perf_counter()
    csv_path = write_csv(args.work / f"boxes-{args.frames}.csv", args.frames)
    print(f"detections CSV {csv_path} ({csv_path.stat().st_size / 1e6:.0f} MB, {args.frames} frame-sets) "
          f"ready in {time.perf_counter() - started:.0f} s", flush=True)
    out = args.work / "tracks.csv"
    out.unlink(missing_ok=True)
    out.with_name(out.name + ".partial").unlink(missing_ok=True)
    marks: dict[int, float] = {}
    count = 0
    t0 = time.perf_counter()
    print(f"{'frame-sets':>10} {'stream h':>8} {'RSS MB':>8} {'wall s':>8}", flush=True)
    print(f"{0:>10} {0.0:>8.2f} {rss_mb():>8.1f} {0.0:>8.0f}", flush=True)

    def on_row(row) -> None:
        nonlocal count
        count += 1
        if count % args.every == 0 or count == HOUR_FRAMES or count == args.frames:
            marks[count] = rss_mb()
            print(f"{count:>10} {count / FPS / 3600:>8.2f} {marks[count]:>8.1f} {time.perf_counter() - t0:>8.0f}",
                  flush=True)

    summary = run_detections(bundle, csv_path, [open_sink(out, False, with_latency=False)], RuntimeConfig(),
                             notify=lambda m: print("note:", m, flush=True), on_row=on_row)
    print(f"{summary.frames} frame-sets ({summary.located} located) in {summary.wall_s:.0f} s = "
          f"{summary.frame_sets_per_s:.0f} frame-sets/s", flush=True)
    if HOUR_FRAMES in marks:
        hour, last = marks[HOUR_FRAMES], marks[max(marks)]
        change = (last - hour) / hour * 100.0
        verdict = "PASS" if abs(change) <= 10.0 else "FAIL"
        print(f"RSS after 1 h {hour:.1f} MB, at the end {last:.1f} MB: {change:+.1f} % ({verdict}: within 10 %)")
    if not args.keep_output:
        out.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
