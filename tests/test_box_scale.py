"""Per-camera box-scale correction (issue 12 item 5): stored in the run and the bundle, applied by every positioner
before the estimator; the sensitivity rows and their check."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks.untrained_bundle import approach_boxes, make_run


@pytest.fixture(scope="module")
def runs(tmp_path_factory, registry):
    pytest.importorskip("torch")
    from towerkit.train.box_scale import write_box_scale_run

    root = tmp_path_factory.mktemp("box-scale")
    parent = make_run(root / "run", registry, network={"calibration_hidden": (32, 32), "feature_dim": 32,
                                                        "lstm_hidden": 32, "lstm_layers": 2, "anchor": "relative"})
    factors = {"wsss-cam1": (0.95, 1.02), "wsss-cam2": (1.04, 1.0)}
    write_box_scale_run(parent, factors, root / "corrected", "box-scale correction fitted on a test")
    return parent, root / "corrected", factors


def _boxes(registry):
    boxes = np.stack([approach_boxes(registry, c, 20) for c in ("wsss-cam1", "wsss-cam2")], axis=1)
    return boxes.astype(np.float32), np.ones(boxes.shape[:2], bool)


def test_corrected_run_applies_its_factors_before_the_estimator(runs, registry):
    from towerkit.train import TorchPositioner

    parent, corrected, factors = runs
    config = json.loads((corrected / "config.json").read_text())
    assert [tuple(c["box_scale"]) for c in config["cameras"]] == list(factors.values())
    assert config["weights_sha256"] == json.loads((parent / "config.json").read_text())["weights_sha256"]
    assert "box-scale correction" in config["lineage"][-1]
    boxes, detected = _boxes(registry)
    scaled = boxes.copy()
    scaled[..., 2:4] *= np.array(list(factors.values()), np.float32)[None]
    got = TorchPositioner.load(corrected).predict_batch(boxes, detected).runway_m
    want = TorchPositioner.load(parent).predict_batch(scaled, detected).runway_m
    plain = TorchPositioner.load(parent).predict_batch(boxes, detected).runway_m
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.max(np.abs(got - plain)) > 1.0  # the factors do move the positions


def test_bundle_carries_the_factors_and_onnx_applies_them(runs, registry, tmp_path):
    from towerkit.bundle import open_bundle
    from towerkit.export import build_bundle
    from towerkit.train import TorchPositioner

    _, corrected, factors = runs
    bundle = open_bundle(build_bundle(corrected, tmp_path / "b.tkb").path)
    assert {c.id: tuple(c.box_scale) for c in bundle.manifest.cameras} == factors
    boxes, detected = _boxes(registry)
    onnx = bundle.positioner().predict_batch(boxes, detected).runway_m
    torch_m = TorchPositioner.load(corrected).predict_batch(boxes, detected).runway_m
    np.testing.assert_allclose(onnx, torch_m, atol=0.05)


def test_box_scale_run_refuses_its_parent_and_absurd_factors(runs):
    from towerkit.errors import DataError, ModelMismatchError
    from towerkit.train.box_scale import write_box_scale_run

    parent, _, _ = runs
    with pytest.raises(DataError, match="own run directory"):
        write_box_scale_run(parent, {"wsss-cam1": (0.9, 1.0)}, parent, "x")
    with pytest.raises(DataError, match="box-scale factors"):
        write_box_scale_run(parent, {"wsss-cam1": (3.0, 1.0)}, parent.parent / "bad", "x")
    with pytest.raises(ModelMismatchError, match="no camera"):
        write_box_scale_run(parent, {"wsss-cam9": (1.0, 1.0)}, parent.parent / "bad", "x")


def test_scaled_set_changes_only_the_detected_sizes_and_rows_carry_the_check():
    from towerkit.evaluate.box_scale import ScaleBin, ScaleRow, scaled_set, width_checks

    from .evaluate_helpers import eval_set

    samples = eval_set()
    wide = scaled_set(samples, "width", 1.05)
    ok = samples.detected
    np.testing.assert_allclose(wide.boxes_px[ok][:, 2], samples.boxes_px[ok][:, 2] * 1.05)
    np.testing.assert_array_equal(wide.boxes_px[ok][:, [0, 1, 3]], samples.boxes_px[ok][:, [0, 1, 3]])

    def row(factor, ratio, corrected=False):
        bins = (ScaleBin(label="(0,2]", n=3, mean_m=ratio * 10, nominal_m=10.0, ratio_to_nominal=ratio),)
        return ScaleRow(method="learned", axis="width", factor=factor, bins=bins, overall_m=ratio * 10,
                        within_limit=ratio <= 2.0, corrected=corrected)

    checks = width_checks([row(0.95, 1.5), row(1.05, 2.5), row(0.95, 1.0, True), row(1.05, 1.1, True)])
    assert checks == {"learned (before)": False, "learned (after)": True}
