"""Small real inputs for the evaluation tests: simulated approaches (the real simulator at a low frame rate), their
true boxes in the WSSS cameras, detector noise, packed as an EvalSet; and tiny dataset directories on disk."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from towerkit.camera import CameraModel
from towerkit.descriptors import Registry
from towerkit.camera.box_projection import Attitude, BoxProjector
from towerkit.evaluate.samples import EvalSet
from towerkit.evaluate.suite import Geometry
from towerkit.geo import RunwayFrame
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.detect.noise import DetectorNoise, NoiseConfig
from towerkit.sim.observation.observe import observe_boxes
from towerkit.sim.flight.profile import vertical_profile
from towerkit.sim.flight.trajectory import ApproachConfig, Trajectory, simulate_approach

from .conftest import REPO

CAMERAS = ("wsss-cam1", "wsss-cam2")


@lru_cache(maxsize=1)
def registry() -> Registry:
    return Registry.from_root(REPO)


def wsss_geometry(noise: NoiseConfig = NoiseConfig()) -> Geometry:
    reg = registry()
    airport = reg.airport("WSSS")
    frame = RunwayFrame.of(airport, "02L")
    approach = ApproachConfig()
    profile = vertical_profile(frame, approach.default_intercept_nm, approach.glide_slope_transition_m)
    return Geometry(airport, frame, tuple(reg.camera(c) for c in CAMERAS), aircraft_type("B738"), noise, profile.up_m)


def camera_models() -> list[CameraModel]:
    reg = registry()
    return [CameraModel.from_descriptor(reg.camera(c), reg.airport("WSSS")) for c in CAMERAS]


def projector() -> BoxProjector:
    g = wsss_geometry()
    return g.projector()


@lru_cache(maxsize=8)
def trajectory(seed: int, fps: float = 2.0) -> Trajectory:
    """A whole randomised approach (10 NM to the threshold) at a low frame rate: ~430 samples."""
    reg = registry()
    return simulate_approach(reg.airport("WSSS"), "02L", ApproachConfig(fps=fps), np.random.default_rng(seed))


def eval_set(seeds: tuple[int, ...] = (1, 2), noise: NoiseConfig | None = NoiseConfig(), noise_seed: int = 0,
             times: tuple[str, ...] = ("06:00", "12:00"), aircraft_code: str = "B738") -> EvalSet:
    """EvalSet of simulated approaches: true boxes from the simulator's observe_boxes, detections from the noise
    model (noise None: detections = true boxes wherever visible); `aircraft_code`: the type flown."""
    models = camera_models()
    aircraft = aircraft_type(aircraft_code)
    rng = np.random.default_rng(noise_seed)
    parts = []
    for k, seed in enumerate(seeds):
        t = trajectory(seed)
        n = len(t)
        true = np.full((n, len(models), 4), np.nan)
        visible = np.zeros((n, len(models)), dtype=bool)
        boxes = np.full((n, len(models), 4), np.nan)
        detected = np.zeros((n, len(models)), dtype=bool)
        for j, model in enumerate(models):
            xywh, seen = observe_boxes(t, model, aircraft)
            true[:, j], visible[:, j] = xywh, seen
            if noise is None:
                detected[:, j], boxes[:, j] = seen, np.where(seen[:, None], xywh, np.nan)
            else:
                detected[:, j], boxes[:, j] = DetectorNoise(noise).observe(xywh, seen, model.image_size_px, rng)
        parts.append(dict(
            scenario_id=np.full(n, f"s{seed:02d}"), frame=np.arange(n), t_s=np.asarray(t.t_s, np.float64), time_of_day=np.full(n, times[k % len(times)]),
            lat_deg=t.lat_deg, lon_deg=t.lon_deg, h_ell_m=t.h_ell_m,
            runway_m=np.stack([t.along_m, t.cross_m, t.up_m], axis=1), dtt_nm=t.dtt_nm,
            track_deg=t.track_deg, heading_deg=t.heading_deg, pitch_deg=t.pitch_deg, bank_deg=t.bank_deg,
            true_boxes_px=true, visible=visible, boxes_px=boxes, detected=detected,
        ))
    merged = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    return EvalSet(camera_ids=CAMERAS, **merged)


def true_attitude(samples: EvalSet) -> Attitude:
    return Attitude(samples.heading_deg, samples.pitch_deg, samples.bank_deg)


def train_tiny_run(dataset_dir, out, **settings):
    """A one-epoch model on a tiny dataset directory (the evaluation tests' run), trained with the real trainer;
    `settings` override TrainConfig fields (e.g. samples_per_epoch)."""
    from towerkit.train import PhaseConfig, TrainConfig, load_dataset, resolve_airport, train

    data = load_dataset(dataset_dir)
    airport, runway = resolve_airport(data, registry())
    config = TrainConfig(
        val_scenarios=1, batch_size=256,
        calibration=PhaseConfig(epochs=1, lr=2e-3), estimator=PhaseConfig(epochs=1, lr=1e-3),
        finetune=PhaseConfig(epochs=0, lr=1e-4),
    ).model_copy(update=settings)
    train(data, airport, runway, out, config)
    return out
