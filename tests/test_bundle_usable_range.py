"""A model whose added camera has a usable range bundles, verifies and runs, for every range add-camera can choose
(always, from a box width, only when alone): the export's torch reference applies the range as the ONNX positioner
does (issue: `bundle build` refused 'differ from torch by 1.76e+00' for 'only when alone'), and `towerkit run`
(the real CLI, on the smoke frame-sets as a detections CSV) writes the positions torch gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmarks.untrained_bundle import make_run

pytest.importorskip("torch")

import pandas as pd  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from towerkit.bundle import open_bundle, verify_bundle  # noqa: E402
from towerkit.cli.main import app  # noqa: E402
from towerkit.export import build_bundle  # noqa: E402
from towerkit.camera.usable import ONLY_WHEN_ALONE_PX  # noqa: E402
from towerkit.train.checkpoint import load_run, save_run  # noqa: E402


@pytest.fixture(scope="module")
def base_run(tmp_path_factory, registry) -> Path:
    return make_run(tmp_path_factory.mktemp("run") / "run", registry, camera_ids=("wsss-cam1", "wsss-cam2", "wsss-cam3"))


def smoke_detections_csv(bundle, path: Path) -> np.ndarray:
    """The smoke batch as a detections CSV (frame k = smoke row k, one box per camera it masks and whose centre is
    inside that camera's image: the runtime discards the others); the mask of the boxes written."""
    smoke = bundle.manifest.smoke
    boxes, mask = np.array(smoke.boxes_px), np.array(smoke.mask)
    sizes = np.array([(c.intrinsics.width_px, c.intrinsics.height_px) for c in bundle.cameras], float)
    inside = ((boxes[..., :2] >= -0.5) & (boxes[..., :2] <= sizes[None] - 0.5)).all(axis=2)
    written = mask & inside
    rows = [{"frame": k, "t_s": k / 30.0, "camera_id": camera_id, "x_px": boxes[k, i, 0], "y_px": boxes[k, i, 1],
             "w_px": boxes[k, i, 2], "h_px": boxes[k, i, 3], "score": 1.0}
            for k in range(len(boxes)) for i, camera_id in enumerate(bundle.camera_ids) if written[k, i]]
    pd.DataFrame(rows).to_csv(path, index=False)
    return written


@pytest.mark.parametrize("min_width_px", [13.0, ONLY_WHEN_ALONE_PX])  # 0 (always used): every other bundle test
def test_every_usable_range_bundles_verifies_runs_and_matches_torch(base_run: Path, tmp_path: Path, min_width_px: float):
    import torch

    model, config = load_run(base_run)
    model.set_min_box_width("wsss-cam3", min_width_px)
    cameras = tuple(c.model_copy(update={"min_box_width_px": min_width_px}) if c.id == "wsss-cam3" else c
                    for c in config.cameras)
    run = tmp_path / "run"
    save_run(run, model, config.model_copy(update={"cameras": cameras}))
    result = build_bundle(run, tmp_path / "b.tkb")
    assert result.parity_estimate <= 1e-5
    report = verify_bundle(result.path)
    assert report.first_failure is None, report.first_failure
    bundle = open_bundle(result.path)
    smoke = bundle.manifest.smoke
    boxes, mask = np.array(smoke.boxes_px), np.array(smoke.mask)
    small = mask[:, 2] & (boxes[:, 2, 2] < min_width_px) & mask[:, :2].any(axis=1)
    assert small.any()  # the smoke batch exercises the range
    model, _ = load_run(run)
    with torch.no_grad():
        box_tensor = torch.as_tensor(boxes, dtype=torch.float32)
        expected = model.estimate_m(box_tensor, model.usable(box_tensor, torch.as_tensor(mask))).double().numpy()
    got = bundle.positioner(threads=1).predict_batch(boxes, mask).runway_m
    rows = mask.any(axis=1)
    np.testing.assert_allclose(got[rows], expected[rows], atol=1e-3)  # metres: the runtime's positions are torch's

    # run: the CLI over the smoke frame-sets writes torch's positions (per-frame estimates: --no-track)
    written = smoke_detections_csv(bundle, tmp_path / "boxes.csv")
    result = CliRunner().invoke(app, ["run", "--bundle", str(result.path), "--detections", str(tmp_path / "boxes.csv"),
                                      "--out", str(tmp_path / "out.csv"), "--no-track"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    with torch.no_grad():
        box_tensor = torch.as_tensor(boxes, dtype=torch.float32)
        expected = model.estimate_m(box_tensor, model.usable(box_tensor, torch.as_tensor(written))).double().numpy()
    out = pd.read_csv(tmp_path / "out.csv")
    assert len(out) == len(boxes) and (out.lat_deg.notna() == written.any(axis=1)).all() and written.all(axis=1).any()
    out, expected = out[written.any(axis=1)], expected[written.any(axis=1)]
    np.testing.assert_allclose(out.along_m, expected[:, 0], atol=0.02)  # the CSV keeps centimetres
    np.testing.assert_allclose(out.cross_m, expected[:, 1], atol=0.02)
    lat, lon, _ = bundle.runway_frame().runway_to_geodetic(expected[:, 0], expected[:, 1], np.zeros(len(expected)))
    np.testing.assert_allclose(out.lat_deg, lat, atol=1e-7)
    np.testing.assert_allclose(out.lon_deg, lon, atol=1e-7)
