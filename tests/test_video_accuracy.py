"""Issue 12's done-when test: a short rendered clip goes through the detector and the estimator, and the positions
are checked against the renderer's truth with a bound that a wrong box convention would break.

Real components throughout: a default (anchored) model trained by the real trainer on a tiny dataset, exported to
an ONNX bundle; a clip rendered by the simulator and written as mp4 by OpenCV; the bundle's own detection stage
(`contrast`, ROI mode, running mean: what `towerkit run` builds) reading it back. The estimator is scored on the
detector's boxes with both cameras (they triangulate from the box centres). The bound sits between the correct
chain's error and the error under a corner-for-centre mistake (x, y at the box's top-left corner) on the same boxes;
measured (2026-12-19, 2 cores): 39.8 m correct, 94.2 m with corners, bound 60 m.

Not covered here: a 2 px width bias. The anchored two-camera estimate absorbs it at 3 NM (measured 39.8 -> 44.2 m:
triangulation, not wingspan, gives the range there), and this tiny model's one-camera estimate (where the width is
the range) is about 2 km off even on correct boxes, so no bound separates the two. The box-scale sensitivity table
(towerkit.evaluate.box_scale) measures width biases on a fully trained run instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from .evaluate_helpers import CAMERAS, registry, train_tiny_run

#: Mean horizontal error bound (m) on the clip's frame-sets, both cameras.
FUSED_BOUND_M = 60.0


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """(bundle positioner, runway frame, detector boxes per camera (F, 4), detected (F, 2), truth table)."""
    pytest.importorskip("torch")
    import cv2

    from towerkit.bundle import open_bundle
    from towerkit.camera import CameraModel
    from towerkit.detect.stage import detection_stage
    from towerkit.export import build_bundle
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset
    from towerkit.sim.rendering.render import render_scenario

    root = tmp_path_factory.mktemp("video-accuracy")
    reg = registry()
    wsss = reg.airport("WSSS")
    generate_dataset(wsss, "02L", [reg.camera(c) for c in CAMERAS],
                     DatasetConfig(n_scenarios=10, approach=ApproachConfig(fps=1.0)), root / "data")
    run = train_tiny_run(root / "data", root / "run", samples_per_epoch=8192)
    bundle = open_bundle(build_bundle(run, root / "WSSS-02L.tkb").path)
    trajectory = simulate_approach(wsss, "02L", ApproachConfig(), np.random.default_rng(7))
    start = int(np.nonzero(trajectory.dtt_nm <= 3.0)[0][0])
    cameras = [CameraModel.from_descriptor(reg.camera(c), wsss) for c in CAMERAS]
    clip = render_scenario(trajectory.slice(start), cameras, aircraft_type("B738"), "12:00", root / "clip",
                           max_seconds=0.4, seed=2)
    boxes = np.zeros((clip.frames, len(CAMERAS), 4))
    detected = np.zeros((clip.frames, len(CAMERAS)), bool)
    for slot, camera_id in enumerate(CAMERAS):
        stage = detection_stage(bundle.detector, camera_id)
        capture = cv2.VideoCapture(str(clip.videos[camera_id]))
        for frame in range(clip.frames):
            ok, image = capture.read()
            assert ok, (camera_id, frame)
            chosen = stage(image).chosen_xywh
            if chosen is not None:
                boxes[frame, slot], detected[frame, slot] = chosen, True
        capture.release()
    truth = pd.read_csv(clip.truth_csv).drop_duplicates("frame").sort_values("frame")
    return bundle.positioner(), bundle.runway_frame(), boxes, detected, truth


def _mean_error_m(positioner, frame, boxes, detected, truth, slots) -> float:
    used = np.zeros_like(detected)
    used[:, slots] = detected[:, slots]
    keep = used.any(axis=1)
    pred = positioner.predict_batch(boxes[keep], used[keep]).runway_m
    along, cross, _ = frame.geodetic_to_runway(truth["lat_deg"].to_numpy()[keep], truth["lon_deg"].to_numpy()[keep],
                                                truth["h_ell_m"].to_numpy()[keep])
    return float(np.mean(np.hypot(pred[:, 0] - along, pred[:, 1] - cross)))


def _error(chain, boxes) -> float:
    positioner, frame, _, detected, truth = chain
    return _mean_error_m(positioner, frame, boxes, detected, truth, [0, 1])


def test_rendered_clip_through_detector_and_estimator_is_within_the_bound(chain):
    _, _, boxes, detected, _ = chain
    assert detected.all(), "the contrast detector finds the aircraft in every frame at 3 NM, 12:00"
    error = _error(chain, boxes)
    assert error <= FUSED_BOUND_M, error


def test_the_bound_breaks_under_a_corner_for_centre_mistake(chain):
    """The same detector boxes read with x, y at the top-left corner fail the same bound."""
    _, _, boxes, _, _ = chain
    corner = boxes.copy()
    corner[..., :2] -= corner[..., 2:4] / 2.0
    error = _error(chain, corner)
    assert error > FUSED_BOUND_M, error
