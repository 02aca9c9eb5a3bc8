"""The fitted detector error model (towerkit.detect.fitted_errors): fitting recovers a known bias, recall and spread;
its draws reproduce them; a dataset simulated with it carries the bias in its boxes and says where they came from;
the fit workflow runs the real renderer and detector end to end; bad model files exit 2 in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from towerkit.detect.fitted_errors import FittedErrors, fit_errors, read_fitted_errors
from towerkit.errors import DataError

from .evaluate_helpers import CAMERAS, registry
from .test_evaluate_report import towerkit  # noqa: F401  (the in-process CLI runner)


def _pairs(n: int = 4000, seed: int = 0):
    """True boxes 10-40 px wide; the 'detector' draws them 10 % narrow, 1 px right, finds 80 % of the small ones."""
    rng = np.random.default_rng(seed)
    width = rng.uniform(10.0, 40.0, n)
    truth = np.stack([rng.uniform(500, 1400, n), rng.uniform(300, 700, n), width, 0.3 * width], axis=1)
    chosen = truth.copy()
    chosen[:, 0] += 1.0 + rng.normal(0, 0.3, n)
    chosen[:, 2] *= 0.9 + rng.normal(0, 0.02, n)
    missed = (width < 16.0) & (rng.random(n) > 0.8)
    chosen[missed] = np.nan
    return truth, chosen, np.ones(n, bool), np.where(np.arange(n) % 2 == 0, "12:00", "06:00")


def test_fitting_recovers_the_bias_recall_and_spread():
    truth, chosen, visible, tod = _pairs()
    model = fit_errors(truth, chosen, visible, tod, {"backend": "contrast"}, min_samples=30)
    wide = model.cell("12:00", 35.0)
    assert wide.size_rel_mean[0] == pytest.approx(-0.10, abs=0.005) and wide.size_rel_std[0] == pytest.approx(0.02, abs=0.005)
    assert wide.centre_mean_px[0] == pytest.approx(1.0, abs=0.05) and wide.recall == pytest.approx(1.0)
    assert model.cell("06:00", 13.0).recall == pytest.approx(0.8, abs=0.06)
    assert model.cell("12:00", 3.0) is None  # no true box that small: the default noise model draws it
    assert model.cell("23:00", 35.0) == model.cells["all"][6]  # an unseen time of day falls back to every time


def test_draws_reproduce_the_fitted_habits_and_fall_back_where_there_is_no_data():
    truth, chosen, visible, tod = _pairs()
    noise = fit_errors(truth, chosen, visible, tod, {"backend": "contrast"}).noise_for("12:00")
    boxes = np.tile([[900.0, 500.0, 30.0, 9.0]], (3000, 1))
    detected, drawn = noise.observe(boxes, np.ones(3000, bool), (1920, 1080), np.random.default_rng(1))
    assert detected.all()
    assert np.mean(drawn[:, 2] / 30.0 - 1.0) == pytest.approx(-0.10, abs=0.003)
    assert np.mean(drawn[:, 0] - 900.0) == pytest.approx(1.0, abs=0.05)
    tiny = np.tile([[900.0, 500.0, 4.0, 1.5]], (3000, 1))  # no cell: the default noise model (unbiased, misses)
    detected, drawn = noise.observe(tiny, np.ones(3000, bool), (1920, 1080), np.random.default_rng(2))
    assert 0.7 < detected.mean() < 0.95 and abs(np.nanmean(drawn[:, 2]) - 4.0) < 0.05


def test_a_dataset_drawn_from_the_model_carries_its_bias_and_its_source(tmp_path):
    from towerkit.data import load_dataset
    from towerkit.sim.flight.trajectory import ApproachConfig
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset

    truth, chosen, visible, tod = _pairs()
    model = fit_errors(truth, chosen, visible, tod, {"backend": "contrast"}, source="synthetic pairs")
    reg = registry()
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS],
                     DatasetConfig(n_scenarios=2, approach=ApproachConfig(fps=1.0, start_dtt_nm=3.0),
                                   detector_errors=model), tmp_path / "d")
    data = load_dataset(tmp_path / "d")
    rows = data.boxes[(data.boxes["detected"] == 1) & data.boxes["true_w_px"].between(12.0, 40.0)]  # fitted widths
    assert len(rows) > 50
    assert np.median(rows["w_px"] / rows["true_w_px"]) == pytest.approx(0.9, abs=0.01)
    boxes = data.summary()["boxes"]
    assert boxes["source"] == "detector error model" and boxes["detector"] == {"backend": "contrast"}
    assert "model" not in boxes and data.manifest["boxes"]["model"]["cells"]  # the table stays in the dataset


def test_fit_workflow_renders_detects_and_writes_a_model_simulate_reads(tmp_path, monkeypatch, capsys):
    from towerkit.sim.flight.trajectory import ApproachConfig
    from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset
    from towerkit.workflows.detector_errors import FitErrorsConfig, fit_detector_errors

    reg = registry()
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS],
                     DatasetConfig(n_scenarios=10, approach=ApproachConfig(start_dtt_nm=3.0), max_seconds=1.0),
                     tmp_path / "data")
    config = FitErrorsConfig(window_starts_nm=(2.99,), window_seconds=0.5, min_samples=5)
    model, info = fit_detector_errors(tmp_path / "data", tmp_path / "errors.json", tmp_path / "cache", config, reg,
                                      workers=1)
    assert info["streams"] == 2 * len(info["fit_scenarios"]) and not set(info["fit_scenarios"]) & set(
        info["held_out_val_scenarios"])
    assert read_fitted_errors(tmp_path / "errors.json") == model
    cells = [c for c in model.cells["all"] if c is not None]
    assert cells and all(c.recall > 0.8 for c in cells)  # 3 NM: the detector finds the aircraft
    assert all(abs(c.size_rel_mean[0]) < 0.5 for c in cells)  # boxes on the aircraft, not corners or noise
    code, _, err = towerkit(monkeypatch, capsys, "simulate", "--scenarios", "2", "--max-seconds", "0.5",
                            "--detector-errors", str(tmp_path / "errors.json"), "--out", str(tmp_path / "fit-data"))
    assert code == 0, err
    assert json.loads((tmp_path / "fit-data" / "manifest.json").read_text())["boxes"]["source"] == "detector error model"


def test_a_bad_model_file_is_one_line(tmp_path, monkeypatch, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"detector": {}, "cells": {"all": [{"n_visible": -1}]}}))
    with pytest.raises(DataError, match="bad.json: cells.all"):
        read_fitted_errors(bad)
    code, _, err = towerkit(monkeypatch, capsys, "simulate", "--scenarios", "1", "--detector-errors", str(bad),
                            "--out", str(tmp_path / "x"))
    assert code == 2 and "bad.json" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
    assert FittedErrors.model_validate(json.loads(json.dumps({"detector": {}, "cells": {}}))).cell("12:00", 10) is None
