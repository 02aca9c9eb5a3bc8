"""Whole training against `camera add`, back to back on one dataset (issue 15: training <= 8 min on 2 cores,
add-camera <= 5 % of it).

    .venv/bin/python benchmarks/training_time.py --data DATA --work DIR [--threads 2] [--seed 20261216]
        [--camera cameras/WSSS/wsss-cam3.yaml] [--json OUT.json]

DATA is a dataset directory (`towerkit simulate`, or a benchmark's OUT/data). The two commands a user runs, timed
as processes (wall seconds, imports included) and by what each writes (config.json: the training phases'
`seconds`; the add-camera report's `seconds` and its `stages`):

    towerkit train --data DATA --out DIR/run --seed SEED --threads T
    towerkit camera add CAMERA --model DIR/run --data DATA --out DIR/run-added --seed SEED --threads T

Two ratios of add-camera over training, both measured in this run (a busy machine moves both): the processes'
wall times, and the work alone (add_camera's own clock over the training phases' seconds: no interpreter start,
imports or data loading, which a 15-second command cannot amortise as a 5-minute one does). The reference
workload (benchmarks/reference.py) is timed before, between and after, and the load average is recorded with
each, because the two cores are shared.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.reference import ReferenceClock  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _towerkit(*args: str) -> float:
    """Run one towerkit command (the console script beside this interpreter), fail loudly, return its wall
    seconds."""
    started = time.perf_counter()
    subprocess.run([str(Path(sys.executable).parent / "towerkit"), *args], check=True, cwd=REPO,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--work", type=Path, required=True)
    parser.add_argument("--camera", default="cameras/WSSS/wsss-cam3.yaml")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=20261216)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    run, added = args.work / "run", args.work / "run-added"
    for path in (run, added):
        if path.exists():
            raise SystemExit(f"{path}: exists; give an empty --work")
    clock = ReferenceClock()
    loads = {"start": _load()}
    clock.sample()
    train_wall = _towerkit("train", "--data", str(args.data), "--out", str(run), "--seed", str(args.seed),
                           "--threads", str(args.threads))
    loads["after_train"] = _load()
    clock.sample()
    add_wall = _towerkit("camera", "add", args.camera, "--model", str(run), "--data", str(args.data),
                         "--out", str(added), "--seed", str(args.seed), "--threads", str(args.threads))
    loads["after_add"] = _load()
    clock.sample()
    trained = json.loads((run / "config.json").read_text())
    phases = {p["name"]: round(float(p["seconds"]), 2) for p in trained["metrics"]["phases"]}
    camera_id = next(iter(json.loads((added / "config.json").read_text())["metrics"]["add_camera"]))
    report = json.loads((added / "config.json").read_text())["metrics"]["add_camera"][camera_id]
    result = {
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "threads": args.threads, "seed": args.seed,
        "data": str(args.data), "camera": camera_id, "load_average_1min": loads,
        "train_process_s": round(train_wall, 1), "train_phase_seconds": phases,
        "add_camera_process_s": round(add_wall, 1), "add_camera_seconds": report.get("seconds"),
        "add_camera_stages": report.get("stages"), "add_camera_min_box_width_px": report.get("min_box_width_px"),
        "add_camera_over_train_process": round(add_wall / train_wall, 4),
        # the work alone: add_camera's own clock over the training phases' (no interpreter start, imports, loading)
        "add_camera_over_train_phases": round(float(report.get("seconds") or 0.0) / max(sum(phases.values()), 1e-9), 4),
        "train_test_euclidean_m": [round(b["euclidean_m_mean"], 2) for b in trained["metrics"]["test"]["bins"]],
        "with_camera_test_euclidean_m": [round(b["euclidean_m_mean"], 2) for b in report["with_camera"]["bins"]],
        "train_process_ref": clock.ratio(train_wall * 1000.0), "add_camera_process_ref": clock.ratio(add_wall * 1000.0),
        **clock.summary(),
    }
    print(json.dumps(result, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
