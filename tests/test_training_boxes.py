"""Which boxes a model was trained on travels with it (run config -> bundle manifest), and `towerkit run` says once,
before the first frame, when it runs a detector the model was not trained on; a replayed detections CSV (any
detector's) and the oracle (the same noise model) are not warned about."""

from __future__ import annotations

import pytest

from benchmarks.untrained_bundle import approach_boxes, make_run, write_clip
from towerkit.bundle.training_boxes import detector_mismatch, training_boxes
from towerkit.detect.spec import DetectorSpec

from .evaluate_helpers import CAMERAS
from .evaluate_helpers import registry as descriptors
from .test_evaluate_report import towerkit  # noqa: F401  (the in-process CLI runner)

SIMULATED = {"source": "simulated", "noise_model": {"name": "DetectorNoise", "config": {"centre_sigma_px": 0.5}}}


def test_a_datasets_summary_records_its_box_source(tmp_path):
    from towerkit.data import load_dataset
    from towerkit.sim.flight.trajectory import ApproachConfig
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset

    reg = descriptors()
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS],
                     DatasetConfig(n_scenarios=2, approach=ApproachConfig(fps=0.5, start_dtt_nm=3.0)), tmp_path / "d")
    data = load_dataset(tmp_path / "d")
    boxes = data.summary()["boxes"]
    assert boxes == {"source": "simulated", "noise_model": data.manifest["noise_model"]}
    assert training_boxes({"dataset": data.summary()}) == boxes


def test_the_mismatch_rule():
    contrast, oracle = DetectorSpec(), DetectorSpec(backend="oracle")
    assert "simulated boxes" in detector_mismatch({"dataset": {"boxes": SIMULATED}}, contrast)
    assert detector_mismatch({"dataset": {"boxes": SIMULATED}}, oracle) is None
    assert detector_mismatch({"dataset": {"n_scenarios": 0}}, contrast) is None  # an older bundle: it does not say
    by_detector = {"dataset": {"boxes": {"source": "detector", "detector": contrast.model_dump(mode="json")}}}
    assert detector_mismatch(by_detector, contrast) is None
    assert "other settings" in detector_mismatch(by_detector, contrast.with_settings({"k_sigma": 5.0}))


def test_run_warns_once_for_video_and_not_for_replayed_boxes(registry, tmp_path, monkeypatch, capsys):
    from towerkit.export import build_bundle

    run = make_run(tmp_path / "run", registry, dataset={"n_scenarios": 1, "boxes": SIMULATED})
    bundle = build_bundle(run, tmp_path / "b.tkb").path
    boxes = approach_boxes(registry, "wsss-cam1", 5)
    clip = write_clip(tmp_path / "cam1.mp4", boxes[:, :2], boxes[:, 2])
    code, _, err = towerkit(monkeypatch, capsys, "run", "--bundle", str(bundle), "--video", f"wsss-cam1={clip}",
                            "--out", str(tmp_path / "v.csv"), "--no-track")
    assert code == 0, err
    assert err.count("trained on simulated boxes") == 1 and "not on contrast detector boxes" in err
    csv = tmp_path / "boxes.csv"
    csv.write_text("frame,t_s,camera_id,x_px,y_px,w_px,h_px,score\n"
                   + "".join(f"{i},{i / 30:.4f},wsss-cam1,{b[0]},{b[1]},{b[2]},{b[3]},0.9\n" for i, b in enumerate(boxes)))
    code, _, err = towerkit(monkeypatch, capsys, "run", "--bundle", str(bundle), "--detections", str(csv),
                            "--out", str(tmp_path / "d.csv"), "--no-track")
    assert code == 0, err
    assert "trained on simulated boxes" not in err
