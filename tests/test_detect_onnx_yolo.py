"""The onnx-yolo backend on real onnxruntime sessions of small graphs built with the onnx helper API.

Each graph ignores its image and outputs a Constant in one YOLO layout, so the decoded boxes are known exactly:
the expected frame coordinates below are worked out by hand from the letterbox rule (scale r = min(W/w, H/h),
even padding, YOLO's continuous coordinates -> towerkit's pixel centres: x = (u - pad) / r - 0.5).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from towerkit.detect.backends.letterbox import letterbox, letterbox_params, unletterbox_xywh
from towerkit.detect.backends.yolo_decode import decode, detect_layout
from towerkit.detect.registry import DetectorRegistry
from towerkit.errors import DetectorError


def constant_model(path: Path, output: np.ndarray, input_shape=(1, 3, 640, 640), input_type=TensorProto.FLOAT,
                   extra_input: bool = False) -> Path:
    """An ONNX model whose single output is `output`, whatever image it is given."""
    node = helper.make_node("Constant", [], ["boxes"], value=numpy_helper.from_array(output.astype(np.float32)))
    inputs = [helper.make_tensor_value_info("images", input_type, list(input_shape))]
    if extra_input:
        inputs.append(helper.make_tensor_value_info("scale", TensorProto.FLOAT, [1]))
    graph = helper.make_graph([node], "constant-yolo", inputs,
                              [helper.make_tensor_value_info("boxes", TensorProto.FLOAT, list(output.shape))])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


@pytest.fixture(scope="module")
def registry():
    return DetectorRegistry()


FRAME_1280x720 = np.full((720, 1280, 3), 90, np.uint8)
# in the 640 x 640 input a 1280 x 720 frame is scaled by 0.5 to 640 x 360 and padded by 140 rows at the top
U, V, W, H = 320.0, 320.0, 64.0, 32.0
EXPECTED = [(U - 0) / 0.5 - 0.5, (V - 140) / 0.5 - 0.5, W / 0.5, H / 0.5]  # 639.5, 359.5, 128, 64


def v5_rows(classes: int = 6) -> np.ndarray:
    rows = np.zeros((12, 5 + classes), np.float32)  # 12 candidates: more than attributes, as the rule expects
    rows[:, :4] = [10, 10, 4, 4]
    rows[0, :5] = [U, V, W, H, 0.9]
    rows[0, 5 + 4] = 0.8  # airplane, score 0.72
    rows[1, :5] = [U + 2, V, W, H, 0.9]
    rows[1, 5 + 4] = 0.5  # overlapping airplane, score 0.45: NMS drops it
    rows[2, :5] = [100, 300, 20, 10, 0.9]
    rows[2, 5 + 2] = 0.9  # a car: not an airplane
    rows[3, :5] = [500, 300, 20, 10, 0.2]
    rows[3, 5 + 4] = 0.5  # airplane below the score threshold (0.10)
    return rows[None]


def test_v5_grid_layout_is_decoded_filtered_and_mapped_back(registry, tmp_path):
    detector = registry.create("onnx-yolo", model=str(constant_model(tmp_path / "v5.onnx", v5_rows())))
    assert detector.info.input_size_px == (640, 640) and detector.info.wants_tiling
    dets = detector(FRAME_1280x720)
    np.testing.assert_allclose(dets.xywh, [EXPECTED], atol=1e-4)
    np.testing.assert_allclose(dets.score, [0.72], atol=1e-6)
    assert dets.class_id.tolist() == [4]
    every_class = registry.create("onnx-yolo", model=str(tmp_path / "v5.onnx"), classes=None)(FRAME_1280x720)
    assert sorted(every_class.class_id.tolist()) == [2, 4]


def test_v8_layout_is_decoded(registry, tmp_path):
    columns = np.zeros((4 + 5, 20), np.float32)  # (4 + C, N) with C = 5, 20 candidates
    columns[:4, :] = [[5], [5], [2], [2]]
    columns[:, 3] = [U, V, W, H, 0, 0, 0, 0, 0.66]
    detector = registry.create("onnx-yolo", model=str(constant_model(tmp_path / "v8.onnx", columns[None])))
    dets = detector(FRAME_1280x720)
    np.testing.assert_allclose(dets.xywh, [EXPECTED], atol=1e-4)
    np.testing.assert_allclose(dets.score, [0.66], atol=1e-6)


def test_v7_end_to_end_layout_is_decoded(registry, tmp_path):
    rows = np.array([
        [0, U - W / 2, V - H / 2, U + W / 2, V + H / 2, 4, 0.8],
        [1, U - W / 2, V - H / 2, U + W / 2, V + H / 2, 4, 0.8],  # another image of the batch
        [0, 10, 10, 30, 20, 0, 0.9],  # a person
    ], np.float32)
    detector = registry.create("onnx-yolo", model=str(constant_model(tmp_path / "e2e.onnx", rows)))
    np.testing.assert_allclose(detector(FRAME_1280x720).xywh, [EXPECTED], atol=1e-4)


def test_non_square_input_and_float16_models(registry, tmp_path):
    # 1920 x 1080 into 640 x 384: r = min(640/1920, 384/1080) = 1/3, new size 640 x 360, 12 rows of padding on top
    rows = v5_rows()
    rows[0, 0, :4] = [100, 112, 20, 10]
    path = constant_model(tmp_path / "wide.onnx", rows, input_shape=(1, 3, 384, 640), input_type=TensorProto.FLOAT16)
    detector = registry.create("onnx-yolo", model=str(path))
    dets = detector(np.zeros((1080, 1920, 3), np.uint8))
    np.testing.assert_allclose(dets.xywh[0], [100 * 3 - 0.5, (112 - 12) * 3 - 0.5, 60, 30], atol=1e-4)
    tensor, _ = detector.preprocess(np.zeros((1080, 1920, 3), np.uint8))
    assert tensor.shape == (1, 3, 384, 640) and tensor.dtype == np.float16


def test_dynamic_input_takes_the_input_size_setting(registry, tmp_path):
    path = constant_model(tmp_path / "dyn.onnx", v5_rows(), input_shape=("batch", 3, "height", "width"))
    assert registry.create("onnx-yolo", model=str(path)).info.input_size_px == (640, 640)
    detector = registry.create("onnx-yolo", model=str(path), input_size=[320, 320])
    tensor, box = detector.preprocess(FRAME_1280x720)
    assert tensor.shape == (1, 3, 320, 320) and box.pad_top_px == 70
    with pytest.raises(DetectorError, match="conflicts with the model's fixed input"):
        registry.create("onnx-yolo", model=str(constant_model(tmp_path / "v5.onnx", v5_rows())), input_size=[320, 320])


def test_preprocessing_is_rgb_scaled_and_grey_padded(registry, tmp_path):
    detector = registry.create("onnx-yolo", model=str(constant_model(tmp_path / "v5.onnx", v5_rows())))
    frame = np.zeros((720, 1280, 3), np.uint8)
    frame[:, :, 0] = 255  # pure blue in BGR
    tensor, _ = detector.preprocess(frame)
    np.testing.assert_allclose(tensor[0, :, 320, 320], [0.0, 0.0, 1.0])  # RGB order: blue is the last channel
    np.testing.assert_allclose(tensor[0, :, 10, 320], [114 / 255] * 3, rtol=1e-6)  # top padding row
    assert not frame[:, :, 1:].any()  # the caller's frame is untouched


def test_missing_and_broken_model_files_are_clear_errors(registry, tmp_path):
    with pytest.raises(DetectorError, match="does not exist; pass model=PATH"):
        registry.create("onnx-yolo", model=str(tmp_path / "nope.onnx"))
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"this is not a protobuf")
    with pytest.raises(DetectorError, match="is not a loadable ONNX model"):
        registry.create("onnx-yolo", model=str(junk))
    with pytest.raises(DetectorError, match="needs model=PATH"):
        registry.create("onnx-yolo")
    two = constant_model(tmp_path / "two.onnx", v5_rows(), extra_input=True)
    with pytest.raises(DetectorError, match="one NCHW image input"):
        registry.create("onnx-yolo", model=str(two))


def test_layout_rule_and_its_ambiguity():
    assert detect_layout((1, 25200, 85)) == "v5"
    assert detect_layout((1, 84, 8400)) == "v8"
    assert detect_layout((300, 7)) == "e2e"
    with pytest.raises(DetectorError, match="ambiguous"):
        detect_layout((1, 6, 6))
    assert detect_layout((1, 6, 6), num_classes=1) == "v5"  # 6 == 5 + 1; 6 != 4 + 1
    assert detect_layout((1, 5, 7), num_classes=1) == "v8"  # 5 == 4 + 1; 7 != 5 + 1
    with pytest.raises(DetectorError, match="both"):
        detect_layout((1, 6, 7), num_classes=2)  # 7 == 5 + 2 and 6 == 4 + 2
    with pytest.raises(DetectorError, match="none of"):
        detect_layout((2, 100, 85))


def test_ambiguous_small_output_is_resolved_by_settings(registry, tmp_path):
    rows = v5_rows(classes=6)[:, :4]  # (1, 4, 11): fewer candidates than attributes -> read as v8 by shape
    path = constant_model(tmp_path / "few.onnx", rows)
    assert len(registry.create("onnx-yolo", model=str(path), layout="v5")(FRAME_1280x720)) == 1
    assert len(registry.create("onnx-yolo", model=str(path), num_classes=6)(FRAME_1280x720)) == 1


def test_letterbox_round_trip_is_exact_for_odd_sizes():
    for w, h, iw, ih in [(1920, 1080, 640, 640), (1001, 333, 640, 480), (333, 1001, 416, 416)]:
        box = letterbox_params(w, h, iw, ih)
        assert box.new_width_px <= iw and box.new_height_px <= ih
        centres = np.array([[0.0, 0.0, 1.0, 1.0], [w - 1.0, h - 1.0, 1.0, 1.0]])
        forward = np.column_stack([(centres[:, 0] + 0.5) * box.scale_x + box.pad_left_px,
                                   (centres[:, 1] + 0.5) * box.scale_y + box.pad_top_px,
                                   centres[:, 2] * box.scale_x, centres[:, 3] * box.scale_y])
        np.testing.assert_allclose(unletterbox_xywh(forward, box), centres, atol=1e-9)
    image, box = letterbox(np.zeros((333, 1001, 3), np.uint8), 640, 480)
    assert image.shape == (480, 640, 3) and box.pad_top_px == (480 - box.new_height_px) // 2


def test_decode_keeps_only_allowed_classes_above_threshold():
    xywh, score, cls = decode(v5_rows(), "v5", 0.3, [4])
    assert len(xywh) == 2 and cls.tolist() == [4, 4]  # NMS is the backend's job, not decode's
