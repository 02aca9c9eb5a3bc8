"""Latency of the temporal estimators per frame-set on this machine (issue 13: the estimator part < 5 ms).

    .venv/bin/python benchmarks/temporal_latency.py [--seconds 60] [--json OUT.json]

One simulated WSSS 02L approach at 30 fps (both cameras, the detector noise model), its boxes and a noisy
per-frame estimate (truth + 40 m along / 4 m cross: latency does not depend on the estimate's quality), then per
frame-set, medians and 95th percentiles over the approach after a warm-up second:
- `track`: the causal track filter's step (towerkit.track.Tracker), what `towerkit run` adds per frame-set;
- `smooth`: the fixed-lag smoother's step and release (3 s lag: a 90-step backward pass per frame);
- `box_ekf`: the box EKF's step (towerkit.track.box_ekf: one projection of the type's shape into both cameras);
- `derived`: the derived quantities and their sigmas of one track estimate (towerkit.track.derived).
Each also as a ratio to the fixed reference workload timed in the same process (benchmarks/reference.py), since
the two cores are shared.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.reference import ReferenceClock  # noqa: E402


def _approach(seconds: float):
    from towerkit.camera import CameraModel
    from towerkit.descriptors import Registry
    from towerkit.detect.noise import DetectorNoise, NoiseConfig
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach
    from towerkit.sim.observation.observe import observe_boxes

    registry = Registry.discover()
    airport = registry.airport("WSSS")
    trajectory = simulate_approach(airport, "02L", ApproachConfig(fps=30.0), np.random.default_rng(1))
    n = min(len(trajectory), int(seconds * 30.0))
    models = [CameraModel.from_descriptor(registry.camera(c), airport) for c in ("wsss-cam1", "wsss-cam2")]
    rng = np.random.default_rng(0)
    boxes = np.full((len(trajectory), 2, 4), np.nan)
    detected = np.zeros((len(trajectory), 2), bool)
    for j, model in enumerate(models):
        xywh, seen = observe_boxes(trajectory, model, aircraft_type("B738"))
        detected[:, j], boxes[:, j] = DetectorNoise(NoiseConfig()).observe(xywh, seen, model.image_size_px, rng)
    truth = np.stack([trajectory.along_m, trajectory.cross_m, trajectory.up_m], axis=1)
    estimate = truth[:, :2] + rng.normal(size=(len(truth), 2)) * np.array([40.0, 4.0])
    return airport, models, np.asarray(trajectory.t_s)[:n], boxes[:n], detected[:n], estimate[:n], truth[:n]


def _stats(times_s: list[float], reference_ms: float) -> dict[str, float]:
    ms = np.asarray(times_s[30:]) * 1000.0  # after a warm-up second
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
            "median_ref": float(np.median(ms) / reference_ms)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()

    from towerkit.detect.noise import NoiseConfig
    from towerkit.camera.box_projection import BoxProjector
    from towerkit.geo import RunwayFrame
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.track import DEFAULT_MEASUREMENT, Tracker, TrackerConfig
    from towerkit.track.box_ekf import BoxEkf
    from towerkit.track.derived import DerivedQuantities
    from towerkit.track.smoother import FixedLagSmoother

    clock = ReferenceClock()
    clock.sample()
    airport, models, t, boxes, detected, estimate, truth = _approach(args.seconds)
    frame = RunwayFrame.of(airport, "02L")
    config = TrackerConfig(measurement=DEFAULT_MEASUREMENT)
    times: dict[str, list[float]] = {"track": [], "smooth": [], "box_ekf": [], "derived": []}
    tracker = Tracker(config, frame.touchdown_along_m)
    smoother = FixedLagSmoother(Tracker(config, frame.touchdown_along_m), 3.0)
    projector = BoxProjector.build(frame, models, aircraft_type("B738").box_points_body())
    pitch = aircraft_type("B738").angle_of_attack_deg - frame.runway.ils.glide_slope_deg
    ekf = BoxEkf(projector, frame.runway.course_deg, pitch, NoiseConfig())
    derived = DerivedQuantities(frame, 2)
    seed_sigma = np.array([120.0, 12.0])
    for k in range(len(t)):
        started = time.perf_counter()
        live = tracker.step(t[k], estimate[k])
        times["track"].append(time.perf_counter() - started)
        started = time.perf_counter()
        smoother.step(t[k], estimate[k])
        smoother.ready()
        times["smooth"].append(time.perf_counter() - started)
        started = time.perf_counter()
        ekf.step(t[k], boxes[k], detected[k], estimate[k], seed_sigma, float(truth[k, 2]))
        times["box_ekf"].append(time.perf_counter() - started)
        if live.covariance is not None:
            started = time.perf_counter()
            derived.of(np.concatenate([live.position_m, live.velocity_mps]), live.covariance)
            times["derived"].append(time.perf_counter() - started)
    clock.sample()
    report = {"frames": len(t), "reference_ms": clock.ms, **{k: _stats(v, clock.ms) for k, v in times.items()}}
    print(json.dumps(report, indent=2))
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
