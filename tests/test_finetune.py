"""`towerkit camera finetune`: a run's calibration nets fine-tuned on a recording with truth, estimator frozen.

The recording is the simulator's test approaches written in the recorded format (tests/test_recorded.py), with one
camera's detector drawing its boxes 8 % narrow, the kind of habit the model never saw in training. Fine-tuning that
camera's calibration (the anchored front's effective span and centre offset refitted, then its net and aux head)
on the recording's training blocks must find the 8 %, cut the error on the held-out blocks, and leave every other
weight bit-identical."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from .test_evaluate_report import towerkit  # noqa: F401  (the in-process CLI runner)
from .test_recorded import copy_recording, dataset, recording, run_dir  # noqa: F401  (module fixtures)

NARROW = 0.92


@pytest.fixture(scope="module")
def narrow(recording, tmp_path_factory) -> Path:  # noqa: F811
    """The recording with wsss-cam1's boxes 8 % narrow."""
    out = copy_recording(recording, tmp_path_factory.mktemp("finetune") / "narrow")
    table = pd.read_csv(out / "detections.csv", dtype={"camera_id": str})
    table.loc[table["camera_id"] == "wsss-cam1", "w_px"] *= NARROW
    table.to_csv(out / "detections.csv", index=False)
    return out


def test_finetune_learns_the_cameras_habit_and_touches_nothing_else(run_dir, narrow, tmp_path, monkeypatch,  # noqa: F811
                                                                   capsys):
    from safetensors.numpy import load_file

    out = tmp_path / "tuned"
    code, stdout, err = towerkit(monkeypatch, capsys, "camera", "finetune", str(run_dir), "--recorded", str(narrow),
                                 "--out", str(out), "--camera", "wsss-cam1")
    assert code == 0, err
    assert "held-out blocks, before" in stdout and "wsss-cam1 fine-tuned" in stdout
    config = json.loads((out / "config.json").read_text())
    tuned = config["metrics"]["finetune_recorded"]
    assert tuned["cameras"] == ["wsss-cam1"] and tuned["held_out"] == "test blocks"
    before, after = tuned["before"]["mean_error_m"], tuned["after"]["mean_error_m"]
    assert after < 0.85 * before, (before, after)  # the held-out blocks: never trained on
    # the anchored front's effective span refitted on the recording: this detector's boxes are 8 % narrow
    refit = tuned["geometry_refit"]["wsss-cam1"]
    assert refit["kept"] and refit["span_m"][1] / refit["span_m"][0] == pytest.approx(NARROW, abs=0.02)
    assert config["lineage"][-1].startswith("fine-tuned the calibration of wsss-cam1 on recording")
    old, new = load_file(str(run_dir / "model.safetensors")), load_file(str(out / "model.safetensors"))
    assert old.keys() == new.keys()
    changed = sorted(k for k in old if not (old[k] == new[k]).all())
    assert changed and all("wsss-cam1" in k for k in changed), changed  # only its calibration net and aux head
    # the new run is a run: it evaluates on the same recording
    code, _, err = towerkit(monkeypatch, capsys, "evaluate", "--model", str(out), "--recorded", str(narrow),
                            "--out", str(tmp_path / "report"), "--no-baselines", "--no-robustness")
    assert code == 0, err


def test_finetune_refuses_what_it_cannot_use_in_one_line(run_dir, narrow, tmp_path, monkeypatch, capsys):  # noqa: F811
    import yaml

    cases = {"no source": ([], "exactly one of --recorded"),
             "unknown camera": (["--recorded", str(narrow), "--camera", "wsss-cam9"], "wsss-cam9")}
    other = copy_recording(narrow, tmp_path / "other")
    meta = yaml.safe_load((other / "recording.yaml").read_text())
    meta["runway"] = "20R"
    (other / "recording.yaml").write_text(yaml.safe_dump(meta))
    cases["other runway"] = (["--recorded", str(other)], "the model for WSSS 02L")
    for name, (args, needle) in cases.items():
        out = tmp_path / name.replace(" ", "-")
        code, _, err = towerkit(monkeypatch, capsys, "camera", "finetune", str(run_dir), "--out", str(out), *args)
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, (name, err)
        assert not out.exists()
