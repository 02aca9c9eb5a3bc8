"""ONNX export: parity with torch (<= 1e-5) for 1 to 4 cameras on random and real inputs, graph properties."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from benchmarks.untrained_bundle import SMALL_NETWORK

torch = pytest.importorskip("torch")

from towerkit.export.build import smoke_inputs  # noqa: E402
from towerkit.export.graphs import PARITY_ATOL, export_model, parity, torch_reference  # noqa: E402
from towerkit.bundle.inference import OnnxPositioner  # noqa: E402
from towerkit.bundle.manifest import OutputSpec  # noqa: E402
from towerkit.errors import BundleError  # noqa: E402
from towerkit.model import CameraShape, NetworkConfig, PositionModel  # noqa: E402

OUTPUT = OutputSpec(names=("along_m", "cross_m"), mean_m=(-9000.0, 0.0), std_m=(5200.0, 40.0))


def _cameras(registry, n: int):
    """n WSSS-like cameras: the two real ones, then copies turned a few degrees (each sees the approach)."""
    base = [registry.camera("wsss-cam1"), registry.camera("wsss-cam2")]
    cameras = []
    for i in range(n):
        camera = base[i % 2]
        if i >= 2:
            o = camera.orientation.model_copy(update={"azimuth_deg": camera.orientation.azimuth_deg + 0.5 * i})
            camera = camera.model_copy(update={"id": f"wsss-cam{i + 1}", "orientation": o})
        cameras.append(camera)
    return cameras


def _model(cameras, network: dict, seed: int) -> PositionModel:
    """A random model over `cameras` (descriptors or plain ids), 1920 x 1080 each."""
    torch.manual_seed(seed)
    ids = [getattr(c, "id", c) for c in cameras]
    model = PositionModel(NetworkConfig(**network), [CameraShape(i, 1920, 1080) for i in ids])
    for net in model.calibration.values():  # non-trivial standardisation, so the buffers matter
        net.set_standardisation(torch.tensor([0.1, -0.2, -5.0, -5.5]), torch.tensor([0.3, 0.2, 0.4, 0.5]))
    return model.eval()


def _random_inputs(n: int, batch: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    boxes = np.column_stack([rng.uniform(0, 1919, batch * n), rng.uniform(0, 1079, batch * n),
                             rng.uniform(2, 300, batch * n), rng.uniform(1, 100, batch * n)]).reshape(batch, n, 4)
    subsets = [np.array(m, bool) for m in itertools.product([False, True], repeat=n) if any(m)]
    mask = np.stack([subsets[i % len(subsets)] for i in range(batch)])
    return boxes.astype(np.float32), mask


@pytest.mark.parametrize("n_cameras", [1, 2, 3, 4])
def test_parity_random_and_real_inputs(registry, wsss, n_cameras):
    cameras = _cameras(registry, n_cameras)
    model = _model(sorted(cameras, key=lambda c: c.id), SMALL_NETWORK, seed=n_cameras)
    exported = export_model(model)
    positioner = OnnxPositioner(model.camera_ids, exported.calibration, exported.estimator, OUTPUT)
    ordered = sorted(cameras, key=lambda c: c.id)
    real_boxes, real_mask = smoke_inputs(ordered, wsss, "02L")
    for boxes, mask in [_random_inputs(n_cameras, 37, seed=n_cameras), _random_inputs(n_cameras, 1, seed=9),
                        (real_boxes, real_mask)]:
        gap = parity(model, positioner, boxes, mask)
        assert gap.ok, gap
        assert gap.estimate <= PARITY_ATOL and gap.features <= PARITY_ATOL
    # the estimator graph also takes fewer camera slots than the model has (dynamic camera axis)
    features, _ = torch_reference(model, real_boxes, real_mask)
    session = positioner.sessions["estimator"]
    keep = real_mask[:, 0]
    with torch.no_grad():
        want = model.estimator(torch.as_tensor(features[keep, :1], dtype=torch.float32),
                               torch.ones(int(keep.sum()), 1, dtype=torch.bool)).numpy()
    got = session.run(None, {"features": features[keep, :1].astype(np.float32), "mask": np.ones((int(keep.sum()), 1), bool)})[0]
    assert np.max(np.abs(got - want)) <= PARITY_ATOL


def test_parity_paper_sized_network(registry, wsss):
    """The paper's sizes (Linear 4-128-128-256, LSTM 256 x 2): the LSTM is where float32 drift would show."""
    cameras = _cameras(registry, 2)
    model = _model(cameras, {}, seed=3)
    exported = export_model(model)
    positioner = OnnxPositioner(model.camera_ids, exported.calibration, exported.estimator, OUTPUT)
    boxes, mask = _random_inputs(2, 64, seed=4)
    gap = parity(model, positioner, boxes, mask)
    assert gap.ok, gap
    real = smoke_inputs(cameras, wsss, "02L")
    assert parity(model, positioner, *real).ok


def test_graphs_are_self_contained_with_dynamic_axes():
    import onnx

    model = _model(["cam-a", "cam-b"], SMALL_NETWORK, seed=0)
    exported = export_model(model)
    estimator = onnx.load_model_from_string(exported.estimator)
    assert max(o.version for o in estimator.opset_import if o.domain in ("", "ai.onnx")) >= 17
    assert all(t.data_location != onnx.TensorProto.EXTERNAL for t in estimator.graph.initializer)
    dims = {i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim] for i in estimator.graph.input}
    assert dims == {"features": ["batch", "cameras", SMALL_NETWORK["feature_dim"]], "mask": ["batch", "cameras"]}
    calibration = onnx.load_model_from_string(exported.calibration["cam-a"])
    assert [d.dim_param or d.dim_value for d in calibration.graph.input[0].type.tensor_type.shape.dim] == ["batch", 4]
    assert model.training is False  # export restores the caller's mode


def test_session_options_threads_and_no_spinning():
    from towerkit.bundle.sessions import session_options

    options = session_options(threads=2)
    assert options.intra_op_num_threads == 2 and options.inter_op_num_threads == 1
    assert options.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    with pytest.raises(BundleError, match="threads"):
        session_options(threads=0)


def test_external_data_is_refused():
    import onnx

    from towerkit.bundle.sessions import make_session

    model = _model(["cam-a"], SMALL_NETWORK, seed=0)
    proto = onnx.load_model_from_string(export_model(model).calibration["cam-a"])
    tensor = proto.graph.initializer[0]
    tensor.ClearField("raw_data")
    tensor.data_location = onnx.TensorProto.EXTERNAL
    entry = tensor.external_data.add()
    entry.key, entry.value = "location", "../../etc/passwd"
    with pytest.raises(BundleError, match=r"external data \('../../etc/passwd'\)"):
        make_session(proto.SerializeToString(), "models/calibration-cam-a.onnx")


def test_usable_range_gates_the_same_views_in_torch_and_onnx(monkeypatch):
    """A camera's minimum box width (add-camera's usable range) leaves its small boxes out when another camera saw
    the aircraft, and keeps them when it is alone: the torch model and the ONNX positioner agree to 1e-5, and the
    positioner applies the rule once per batch of frame-sets."""
    import towerkit.positioning.positioner as positioner_module
    from towerkit.camera.usable import usable_views

    model = _model(["cam-a", "cam-b", "cam-c"], SMALL_NETWORK, seed=7)
    model.set_min_box_width("cam-c", 12.0)
    exported = export_model(model)
    gates = [c.min_box_width_px for c in model.cameras]
    positioner = OnnxPositioner(model.camera_ids, exported.calibration, exported.estimator, OUTPUT,
                                min_box_width_px=gates)
    boxes, detected = _random_inputs(3, 64, seed=3)
    boxes[:, 2, 2] = np.where(np.arange(64) % 2 == 0, 8.0, 20.0)  # cam-c: half small, half large
    use = usable_views(boxes, detected, gates)
    small_c = detected[:, 2] & (boxes[:, 2, 2] < 12.0)
    assert not use[small_c & detected[:, :2].any(axis=1), 2].any()  # small and not alone: left out
    assert use[small_c & ~detected[:, :2].any(axis=1), 2].all()  # small but alone: used
    assert np.array_equal(use[~small_c], detected[~small_c])
    with torch.no_grad():
        gated = model.estimator(model.features(torch.from_numpy(boxes), torch.from_numpy(use)), torch.from_numpy(use))
        direct = model(torch.from_numpy(boxes), torch.from_numpy(detected)).estimate
    assert torch.equal(model.usable(torch.from_numpy(boxes), torch.from_numpy(detected)), torch.from_numpy(use))
    assert torch.allclose(gated, direct, atol=1e-6)
    calls = []
    monkeypatch.setattr(positioner_module, "usable_views", lambda *a: calls.append(1) or usable_views(*a))
    positions = positioner.predict_batch(boxes, detected)
    assert len(calls) == 1 and np.array_equal(positions.used, use)
    np.testing.assert_array_equal(positions.runway_m, positioner.to_metres(positioner.estimate_normalised(boxes, use)))
    assert np.abs(positioner.estimate_normalised(boxes, use) - direct.numpy()).max() <= PARITY_ATOL
    ungated = OnnxPositioner(model.camera_ids, exported.calibration, exported.estimator, OUTPUT)
    assert np.abs(ungated.predict_batch(boxes, detected).runway_m - positions.runway_m).max() > 1e-3  # the gate mattered