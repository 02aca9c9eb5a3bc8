"""Test-time perturbations of the robustness study: a wrong camera descriptor, a noisier detector.

(a) a camera out of service is `EvalSet.without_cameras`; (b) `miscalibrated` returns a descriptor whose azimuth and
elevation are off while the observations still come from the true pose (only methods that read descriptors, the
geometric baselines, are affected); (c) `redraw_detections` re-runs the detector noise model (e.g.
`NoiseConfig.scaled(2)`) on the stored true boxes with independent random streams.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from towerkit.descriptors import Camera
from towerkit.evaluate.samples import EvalSet
from towerkit.detect.noise import DetectorNoise, NoiseConfig
from towerkit.sim.flight.scenarios import noise_rng

#: Sign patterns of a miscalibration: every camera off the same way, or alternating cameras off opposite ways.
PATTERNS: tuple[str, ...] = ("common", "opposed")


def miscalibrated(camera: Camera, azimuth_offset_deg: float, elevation_offset_deg: float) -> Camera:
    """The same descriptor with its optical axis turned by the offsets (azimuth wraps into [0, 360))."""
    o = camera.orientation
    orientation = o.model_copy(
        update={
            "azimuth_deg": (o.azimuth_deg + azimuth_offset_deg) % 360.0,
            "elevation_deg": float(np.clip(o.elevation_deg + elevation_offset_deg, -90.0, 90.0)),
        }
    )
    return camera.model_copy(update={"orientation": orientation})


def miscalibration_offsets(camera_ids: Sequence[str], offset_deg: float, pattern: str) -> dict[str, tuple[float, float]]:
    """camera id -> (azimuth, elevation) offsets: 'common' = (+d, +d) everywhere; 'opposed' = camera k (sorted)
    gets (+d, +d) * (-1)^k, so two cameras disagree by 2d."""
    if pattern not in PATTERNS:
        raise ValueError(f"miscalibration pattern must be one of {PATTERNS} (got {pattern!r})")
    out = {}
    for k, camera_id in enumerate(sorted(camera_ids)):
        sign = 1.0 if pattern == "common" or k % 2 == 0 else -1.0
        out[camera_id] = (sign * offset_deg, sign * offset_deg)
    return out


def redraw_detections(
    samples: EvalSet,
    noise: NoiseConfig,
    image_sizes_px: Mapping[str, tuple[int, int]],
    scenario_seeds: Mapping[str, int],
    extra_seed: int = 1,
) -> EvalSet:
    """The same frames with detections drawn afresh from `noise` on the true boxes (visibility unchanged).

    Each (scenario, camera) gets the simulator's independent alternative stream `noise_rng(seed, camera, extra_seed)`
    over that scenario's frames in order, so the result is reproducible and independent of the stored detections.
    """
    model = DetectorNoise(noise)
    boxes = np.full(samples.boxes_px.shape, np.nan)
    detected = np.zeros(samples.detected.shape, dtype=bool)
    for scenario in sorted(set(samples.scenario_id.tolist())):
        rows = np.flatnonzero(samples.scenario_id == scenario)
        rows = rows[np.argsort(samples.frame[rows], kind="stable")]
        if scenario not in scenario_seeds:
            raise KeyError(f"no seed for scenario {scenario!r}")
        for j, camera_id in enumerate(samples.camera_ids):
            rng = noise_rng(int(scenario_seeds[scenario]), camera_id, extra_seed)
            found, noisy = model.observe(
                samples.true_boxes_px[rows, j], samples.visible[rows, j], image_sizes_px[camera_id], rng
            )
            boxes[rows, j], detected[rows, j] = noisy, found
    return samples.with_detections(boxes, detected)
