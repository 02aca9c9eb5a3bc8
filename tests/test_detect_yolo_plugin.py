"""Bring your own YOLO: class names and image size from an Ultralytics-style export's metadata, errors naming the
model's classes, execution providers, tiles batched into one session.run, the second-pass cap, `detectors show`
and `--detector module:callable`. Every model is a real ONNX graph (YOLOv8 layout, dynamic batch axis) run by
onnxruntime."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from towerkit.detect.registry import DetectorRegistry
from towerkit.detect.tiling import TiledDetector, TilingConfig
from towerkit.errors import DetectorError

TOWERKIT = Path(sys.executable).with_name("towerkit")


def v8_model(path: Path, names: dict[int, str] | None, rows: np.ndarray, imgsz: tuple[int, int] | None = (640, 640),
             dynamic: bool = True) -> Path:
    """A YOLOv8-layout graph: (B, 3, H, W) -> (B, 4 + C, N), the same candidates for every image of the batch
    (Expand of a constant to the input's batch size), with Ultralytics' metadata_props."""
    const = numpy_helper.from_array(rows[None].astype(np.float32), "candidates")
    tail = numpy_helper.from_array(np.array(rows.shape, np.int64), "tail")
    nodes = [
        helper.make_node("Shape", ["images"], ["shape"]),
        helper.make_node("Slice", ["shape", "zero", "one"], ["batch"]),
        helper.make_node("Concat", ["batch", "tail"], ["out_shape"], axis=0),
        helper.make_node("Expand", ["candidates", "out_shape"], ["output0"]),
    ]
    inits = [const, tail, numpy_helper.from_array(np.array([0], np.int64), "zero"),
             numpy_helper.from_array(np.array([1], np.int64), "one")]
    size = list(imgsz) if imgsz else ["h", "w"]
    graph = helper.make_graph(nodes, "v8-named", [helper.make_tensor_value_info(
        "images", TensorProto.FLOAT, ["batch" if dynamic else 1, 3, *size])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, ["batch" if dynamic else 1, *rows.shape])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    if names is not None:
        helper.set_model_props(model, {"names": repr(names), "imgsz": repr(list(imgsz or (640, 640))),
                                       "task": "detect", "author": "Ultralytics"})
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def candidates(num_classes: int, hits: list[tuple[float, float, float, float, int, float]]) -> np.ndarray:
    """(4 + C, N) v8 columns; N padded with empty candidates so the attribute axis is the shorter one."""
    n = max(len(hits), 4 + num_classes + 4)
    rows = np.zeros((4 + num_classes, n), np.float32)
    rows[:4, :] = [[10.0], [10.0], [4.0], [4.0]]
    for j, (u, v, w, h, cls, score) in enumerate(hits):
        rows[:4, j] = [u, v, w, h]
        rows[4 + cls, j] = score
    return rows


@pytest.fixture(scope="module")
def registry():
    return DetectorRegistry()


FRAME = np.full((640, 640, 3), 80, np.uint8)


def test_classes_by_name_from_the_export_metadata(registry, tmp_path):
    names = {0: "person", 1: "bird", 2: "aircraft", 3: "helicopter"}
    path = v8_model(tmp_path / "named.onnx", names, candidates(4, [(100, 100, 40, 20, 2, 0.9), (300, 300, 40, 20, 3, 0.8)]))
    default = registry.create("onnx-yolo", model=str(path))
    assert default.class_names == names
    found = default(FRAME)
    assert found.class_id.tolist() == [2] and found.xywh[0, :2].tolist() == pytest.approx([99.5, 99.5])
    both = registry.create("onnx-yolo", model=str(path), classes="aircraft,helicopter")(FRAME)
    assert sorted(both.class_id.tolist()) == [2, 3]
    with pytest.raises(DetectorError, match=r"has no class 'airplane'; its classes: 0=person, 1=bird, 2=aircraft, 3=helicopter"):
        registry.create("onnx-yolo", model=str(path), classes=["airplane"])
    with pytest.raises(DetectorError, match="has no class 7"):
        registry.create("onnx-yolo", model=str(path), classes=[7])


def test_one_class_model_needs_no_class_setting(registry, tmp_path):
    """The old default (COCO class 4) found nothing in a one-class model; now its only class is used."""
    path = v8_model(tmp_path / "one.onnx", {0: "drone"}, candidates(1, [(200, 220, 30, 12, 0, 0.7)]))
    found = registry.create("onnx-yolo", model=str(path))(FRAME)
    assert len(found) == 1 and found.class_id.tolist() == [0]
    unnamed = v8_model(tmp_path / "unnamed.onnx", None, candidates(3, [(200, 220, 30, 12, 0, 0.7)]))
    with pytest.raises(DetectorError, match="cannot tell which classes .* are aircraft .*set classes="):
        registry.create("onnx-yolo", model=str(unnamed))(FRAME)


def test_image_size_comes_from_imgsz_metadata(registry, tmp_path):
    path = v8_model(tmp_path / "dyn.onnx", {0: "airplane"}, candidates(1, [(160, 120, 20, 10, 0, 0.9)]),
                    imgsz=None)  # dynamic H, W; metadata says 640x640 by default -> override below
    model = onnx.load(str(path))
    helper.set_model_props(model, {"names": "{0: 'airplane'}", "imgsz": "[320, 480]"})
    onnx.save(model, str(path))
    detector = registry.create("onnx-yolo", model=str(path))
    assert (detector.input_width_px, detector.input_height_px) == (480, 320)


def test_providers_setting_names_what_is_available(registry, tmp_path):
    path = v8_model(tmp_path / "p.onnx", {0: "airplane"}, candidates(1, []))
    assert registry.create("onnx-yolo", model=str(path), providers="CPUExecutionProvider").session.get_providers() == [
        "CPUExecutionProvider"]
    with pytest.raises(DetectorError, match=r"providers \['NoSuchExecutionProvider'\] are not available.*CPUExecutionProvider"):
        registry.create("onnx-yolo", model=str(path), providers=["NoSuchExecutionProvider"])


def test_tiles_run_in_one_session_call_with_the_same_boxes(registry, tmp_path):
    path = v8_model(tmp_path / "b.onnx", {0: "airplane"}, candidates(1, [(320, 320, 60, 24, 0, 0.9)]))
    batched = registry.create("onnx-yolo", model=str(path))
    assert batched.batched
    calls = []
    run = batched.session.run
    batched.session = type("Counting", (), {"run": lambda self, *a: calls.append(a[1]["images"].shape) or run(*a)})()
    frame = np.full((1080, 1920, 3), 80, np.uint8)
    config = TilingConfig(second_pass=False)
    together = TiledDetector(batched, config)(frame)
    assert calls == [(6, 3, 640, 640)]  # six tiles, one run
    fixed = registry.create("onnx-yolo", model=str(v8_model(tmp_path / "f.onnx", {0: "airplane"},
                                                                candidates(1, [(320, 320, 60, 24, 0, 0.9)]), dynamic=False)))
    assert not fixed.batched
    alone = TiledDetector(fixed, config)(frame)
    np.testing.assert_allclose(together.xywh, alone.xywh)
    assert len(together) == 6  # the constant candidate appears once per tile (centre of each 640 tile)


def test_second_pass_windows_are_capped_at_the_strongest_hits(registry, tmp_path):
    hits = [(40 + 60 * i, 40 + 45 * i, 20, 10, 0, 0.30 + 0.05 * i) for i in range(10)]
    detector = registry.create("onnx-yolo", model=str(v8_model(tmp_path / "many.onnx", {0: "airplane"},
                                                                   candidates(1, hits))))
    calls = []
    inner = detector.__call__

    class Counted:
        info = detector.info

        def __call__(self, image):
            calls.append(image.shape)
            return inner(image)

    frame = np.full((640, 640, 3), 80, np.uint8)
    TiledDetector(Counted(), TilingConfig(max_windows=3, merge_windows=False))(frame)
    assert len(calls) == 1 + 3  # one tile, then three second-pass windows (not ten)


def test_detectors_show_prints_the_settings_schema():
    shown = subprocess.run([str(TOWERKIT), "detectors", "show", "onnx-yolo", "--json"], capture_output=True, text=True)
    assert shown.returncode == 0, shown.stderr
    schema = json.loads(shown.stdout)
    assert schema["required"] == ["model"] and {"classes", "providers", "input_size"} <= set(schema["properties"])
    table = subprocess.run([str(TOWERKIT), "detectors", "show", "contrast"], capture_output=True, text=True)
    assert table.returncode == 0 and "setting" in table.stdout


def test_module_callable_backend_without_packaging(tmp_path):
    """`--detector module:callable` runs a backend that no entry point declares (the plugin template of
    docs/DETECTORS.md, copied verbatim)."""
    doc = (Path(__file__).resolve().parents[1] / "docs/DETECTORS.md").read_text()
    template = doc.split("```python\n", 1)[1].split("```", 1)[0]
    (tmp_path / "my_detector.py").write_text(template)
    code = ("import numpy as np; from towerkit.detect.registry import create_detector; "
            "d = create_detector('my_detector:create', threshold=200); f = np.zeros((64, 96, 3), np.uint8); "
            "f[20:24, 40:50] = 255; r = d(f); print(d.info.name, r.xywh.round(1).tolist())")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "brightest [[44.5, 21.5, 10.0, 4.0]]"
    schema = subprocess.run([str(TOWERKIT), "detectors", "show", "my_detector:create", "--json"], cwd=tmp_path,
                            capture_output=True, text=True, env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert schema.returncode == 0 and "threshold" in json.loads(schema.stdout)["properties"], schema.stderr
