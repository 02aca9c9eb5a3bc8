"""Detections (validated read-only parallel arrays) and deterministic NMS."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from towerkit.detect import Detections, nms
from towerkit.detect.nms import iou_matrix, stable_order
from towerkit.errors import DetectorError


def test_arrays_are_copies_marked_read_only():
    boxes = np.array([[10.0, 20.0, 4.0, 2.0]])
    scores = np.array([0.9])
    dets = Detections(boxes, scores, [4])
    boxes[0, 0] = 99.0
    scores[0] = 0.1
    assert dets.xywh[0, 0] == 10.0 and dets.score[0] == np.float32(0.9)
    assert dets.xywh.dtype == np.float64 and dets.score.dtype == np.float32 and dets.class_id.dtype == np.int32
    with pytest.raises(ValueError):
        dets.xywh[0, 0] = 1.0


@pytest.mark.parametrize(
    ("xywh", "score", "message"),
    [
        (np.zeros((2, 3)), None, r"shape \(N, 4\); received shape \(2, 3\)"),
        ([[1, 2, 3, 4]], [0.5, 0.6], "parallel"),
        ([[1, 2, 0, 4]], None, "positive"),
        ([[1, np.nan, 3, 4]], None, "finite"),
        ([[1, 2, 3, 4]], [np.inf], "finite"),
    ],
)
def test_invalid_input_names_the_problem(xywh, score, message):
    with pytest.raises(DetectorError, match=message):
        Detections(xywh, score)


def test_helpers_return_new_objects_and_keep_the_original():
    dets = Detections([[10, 20, 4, 2], [30, 40, 6, 8]], [0.5, 0.7], [4, 1])
    before = dets.xywh.copy()
    moved = dets.shifted(100, 200)
    np.testing.assert_array_equal(moved.xywh[:, :2], before[:, :2] + [100, 200])
    np.testing.assert_array_equal(moved.xywh[:, 2:], before[:, 2:])
    np.testing.assert_array_equal(dets.scaled(2.0).xywh, before * 2)
    np.testing.assert_array_equal(dets.to_xyxy(), [[8, 19, 12, 21], [27, 36, 33, 44]])
    assert Detections.from_xyxy(dets.to_xyxy(), dets.score, dets.class_id) == dets
    picked = dets.filter(np.array([False, True]))
    assert len(picked) == 1 and picked.class_id[0] == 1
    both = Detections.concatenate([dets, Detections.empty(), picked])
    assert len(both) == 3 and both.score[2] == np.float32(0.7)
    np.testing.assert_array_equal(dets.xywh, before)
    with pytest.raises(DetectorError):
        dets.filter(np.array([True]))
    with pytest.raises(DetectorError):
        dets.scaled(0.0)


def test_empty_has_the_right_shapes():
    empty = Detections.empty()
    assert len(empty) == 0 and empty.xywh.shape == (0, 4) and empty.score.shape == (0,)
    assert len(Detections.concatenate([])) == 0


def test_iou_of_known_boxes():
    a = np.array([[0.0, 0.0, 2.0, 2.0]])
    b = np.array([[1.0, 0.0, 3.0, 2.0], [5.0, 5.0, 6.0, 6.0]])
    np.testing.assert_allclose(iou_matrix(a, b), [[2.0 / 6.0, 0.0]])


def test_nms_keeps_the_best_of_an_overlapping_pair_and_distant_boxes():
    dets = Detections([[10, 10, 10, 10], [11, 10, 10, 10], [100, 100, 5, 5]], [0.6, 0.9, 0.3], [4, 4, 4])
    kept = nms(dets, 0.5)
    np.testing.assert_array_equal(kept.xywh, [[11, 10, 10, 10], [100, 100, 5, 5]])
    assert len(nms(dets, 0.5, class_agnostic=False)) == 2
    other_class = Detections(dets.xywh, dets.score, [4, 1, 4])
    assert len(nms(other_class, 0.5, class_agnostic=False)) == 3


def test_nms_breaks_score_ties_by_position():
    dets = Detections([[12, 10, 10, 10], [10, 10, 10, 10]], [0.5, 0.5])
    np.testing.assert_array_equal(nms(dets, 0.5).xywh, [[10, 10, 10, 10]])


box_rows = st.lists(
    st.tuples(
        st.integers(0, 60), st.integers(0, 60), st.integers(1, 30), st.integers(1, 30),
        st.sampled_from([0.25, 0.5, 0.75, 1.0]), st.sampled_from([0, 4]),
    ),
    max_size=25,
)


def _dets(rows) -> Detections:
    if not rows:
        return Detections.empty()
    arr = np.array(rows, dtype=np.float64)
    return Detections(arr[:, :4], arr[:, 4], arr[:, 5])


@settings(max_examples=150, deadline=None)
@given(rows=box_rows, iou=st.sampled_from([0.0, 0.3, 0.5, 0.9]), agnostic=st.booleans(), seed=st.integers(0, 99))
def test_nms_is_idempotent_order_free_and_leaves_no_overlap(rows, iou, agnostic, seed):
    dets = _dets(rows)
    kept = nms(dets, iou, agnostic)
    assert nms(kept, iou, agnostic) == kept
    shuffled = dets.filter(np.random.default_rng(seed).permutation(len(dets)))
    assert nms(shuffled, iou, agnostic) == kept
    overlap = iou_matrix(kept.to_xyxy(), kept.to_xyxy())
    if not agnostic:
        overlap = np.where(kept.class_id[:, None] == kept.class_id[None, :], overlap, 0.0)
    np.fill_diagonal(overlap, 0.0)
    assert (overlap <= iou).all()
    np.testing.assert_array_equal(stable_order(kept), np.arange(len(kept)))  # output in visiting order


def test_input_is_not_mutated_by_nms():
    dets = _dets([(10, 10, 5, 5, 0.5, 4), (11, 10, 5, 5, 0.9, 4)])
    copy = dets.xywh.copy()
    nms(dets, 0.3)
    np.testing.assert_array_equal(dets.xywh, copy)


def test_the_old_check_frame_name_still_works_for_plugins_but_warns():
    import numpy as np
    import pytest

    from towerkit.detect.protocol import check_frame, check_image
    from towerkit.errors import DetectorError

    image = np.zeros((4, 6, 3), np.uint8)
    with pytest.warns(DeprecationWarning, match="check_image"):
        assert check_frame(image) is image
    with pytest.warns(DeprecationWarning), pytest.raises(DetectorError, match="uint8"):
        check_frame(np.zeros((4, 6), np.float32))
    assert check_image(image) is image
