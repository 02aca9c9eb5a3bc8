"""Inputs for runtime speed measurements (benchmarks/runtime_speed.py) and the bundle / runtime tests: a run
directory with an untrained (random) model over real descriptors, and synthetic sky clips of the nominal approach.

The model is random but shaped and normalised like a real one (box standardisation fitted on the nominal
approach as the cameras see it; target mean/std of an approach out to 10 NM), so parity, runtime and speed checks
see realistic magnitudes without training; weights do not change speed. The tests import this module too, so
both use one implementation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SMALL_NETWORK = {"calibration_hidden": (32, 32), "feature_dim": 32, "lstm_hidden": 32, "lstm_layers": 2, "anchor": "none"}


def make_run(run_dir: Path, registry, camera_ids=("wsss-cam1", "wsss-cam2"), with_height: bool = False,
             network: dict | None = None, seed: int = 0, dataset: dict | None = None) -> Path:
    """Write RUN_DIR (model.safetensors + config.json) for a random model over `camera_ids` of WSSS 02L;
    `dataset` is the summary its config records (default: a note that it is a random test model)."""
    import torch

    from towerkit.export import smoke_inputs
    from towerkit.model import CameraShape, NetworkConfig, PositionModel, box_features_np, fit_standardisation
    from towerkit.train.checkpoint import RunConfig, airport_record, camera_record, save_run

    torch.manual_seed(seed)
    airport = registry.airport("WSSS")
    cameras = [registry.camera(c) for c in camera_ids]
    config = NetworkConfig(**(network if network is not None else SMALL_NETWORK), with_height=with_height)
    model = PositionModel(config, [CameraShape(c.id, c.intrinsics.width_px, c.intrinsics.height_px) for c in cameras])
    boxes, mask = smoke_inputs(cameras, airport, "02L")
    for i, camera in enumerate(cameras):
        k = camera.intrinsics
        feats = box_features_np(boxes[mask[:, i], i], k.width_px, k.height_px)
        mean, std = fit_standardisation(feats + np.random.default_rng(seed).normal(0, 0.05, feats.shape))
        model.calibration[camera.id].set_standardisation(torch.tensor(mean), torch.tensor(std))
    mean_m, std_m = [-9000.0, 0.0, 250.0], [5200.0, 40.0, 260.0]
    n = config.n_outputs
    model.target_scaler.set(mean_m[:n], std_m[:n])
    run_config = RunConfig(
        cameras=tuple(camera_record(c) for c in sorted(cameras, key=lambda c: c.id)),
        airport=airport_record(airport, "02L"), with_height=with_height, network=config,
        normalisation=model.standardisation(),
        dataset=dataset if dataset is not None else {"n_scenarios": 0, "note": "random test model"},
        metrics={"test": {"euclidean_m_mean": 123.0}, "val": {"bins": VAL_BINS}},
    )
    save_run(run_dir, model, run_config)
    return run_dir


#: Per-bin validation rows as towerkit.train.scoring.summarise writes them: the track filter's sigma table.
VAL_BINS = [{"bin_nm": float(e), "n": 100, "along_m_mean": 10.0 * e, "along_m_std": 8.0 * e, "cross_m_mean": 1.0 + e / 2,
             "cross_m_std": 1.0, "euclidean_m_mean": 12.0 * e, "euclidean_m_std": 9.0 * e} for e in (2, 4, 6, 8, 10)]


def approach_boxes(registry, camera_id: str, n_frames: int, start_nm: float = 6.0, speed_mps: float = 70.0,
                   fps: float = 30.0) -> np.ndarray:
    """(n_frames, 4) true boxes of a B737 flying the nominal approach from `start_nm`, as `camera_id` sees it."""
    from towerkit.camera import CameraModel
    from towerkit.camera.coverage import approach_coverage
    from towerkit.geo import RunwayFrame

    airport = registry.airport("WSSS")
    camera = CameraModel.from_descriptor(registry.camera(camera_id), airport)
    distances = start_nm - np.arange(n_frames) * speed_mps / fps / 1852.0
    rows = approach_coverage(camera, RunwayFrame.of(airport, "02L"), distances, 34.32)
    return np.array([[r.x_px, r.y_px, r.width_px, r.width_px * 0.36] for r in rows])


def write_clip(path: Path, centres_px: np.ndarray, spans_px: np.ndarray, size_px=(1920, 1080), fps: float = 30.0,
               seed: int = 0) -> Path:
    """A synthetic sky clip (mp4v) with one small aircraft at each frame's centre (test and benchmark input).

    The noisy sky is made once and the aircraft composited per frame, so a 1080p clip costs a few ms a frame."""
    import cv2

    from towerkit.detect.synthetic import aircraft_coverage, sky_frame

    width, height = size_px
    background, _ = sky_frame(width, height, (), horizon_row=None, seed=seed)
    gray = background[..., 0].astype(np.float32)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    if not writer.isOpened():
        raise OSError(f"OpenCV cannot write an mp4v video to {path}")
    for (x, y), span in zip(np.asarray(centres_px), np.asarray(spans_px)):
        frame = gray.copy()
        coverage, (bx, by, _, _) = aircraft_coverage(float(span))
        ix, iy = int(round(x - bx)), int(round(y - by))
        h, w = coverage.shape
        if 0 <= ix and 0 <= iy and ix + w <= width and iy + h <= height:
            frame[iy:iy + h, ix:ix + w] = frame[iy:iy + h, ix:ix + w] * (1 - coverage) + 40.0 * coverage
        writer.write(cv2.cvtColor(np.clip(frame, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
    writer.release()
    return path
