"""The contrast detector's box width on rendered frames: the size bias that becomes range error (issue 12 item 3).

Real components: the simulator renders a B737-800 on a WSSS approach, the detection stage runs `contrast` as the
runtime does (ROI mode, the running mean of 6 frames it asks for), and the chosen box's width is compared with the
renderer's true box. A 1 px width error at 10 NM is about 2 km of range by wingspan, so the bounds here are tight:
at dawn (06:00) only the landing lights show, and before the lights' span rule (`lights_span_ratio`) the box was the
lights' own, 25-30 % narrower than the wings (measured -5.8 px at 2-4 NM); `towerkit.detect.box_errors` is checked
on the same rows. The per-bin table on the benchmark scenarios is `python benchmarks/detector_bench.py live
--sizes-out DIR` (docs/RENDER.md).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from towerkit.detect.box_errors import box_size_errors, size_bias_table

#: Median |detected - true| width bound (px) at 3 NM: the old lights-only box was -5.8 px off there.
WIDTH_BOUND_PX = 1.5


def _rendered_widths(time_of_day: str, dtt_nm: float, camera_id: str, settings: dict | None = None
                     ) -> pd.DataFrame:
    """box_size_errors rows of 8 frames from `dtt_nm` on, each after 6 frames into the stage's running mean."""
    from towerkit.camera import CameraModel
    from towerkit.descriptors import Registry
    from towerkit.detect.spec import DetectorSpec
    from towerkit.detect.stage import detection_stage
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach
    from towerkit.sim.observation.observe import observe_boxes
    from towerkit.sim.rendering.render import render_frames

    registry = Registry.default()
    airport = registry.airport("WSSS")
    camera = CameraModel.from_descriptor(registry.camera(camera_id), airport)
    aircraft = aircraft_type("B738")
    trajectory = simulate_approach(airport, "02L", ApproachConfig(), np.random.default_rng(7))
    start = int(np.nonzero(trajectory.dtt_nm <= dtt_nm)[0][0])
    clip = trajectory.slice(start)
    stage = detection_stage(DetectorSpec(backend="contrast", mode="roi", settings=settings or {}), camera_id)
    warm, scored = 6, 8
    chosen = []
    for k, image in enumerate(render_frames(clip, camera, aircraft, time_of_day, max_seconds=(warm + scored) / 30,
                                            seed=3)):
        box = stage(image).chosen_xywh
        if k >= warm:
            chosen.append(np.full(4, np.nan) if box is None else box)
    boxes, visible = observe_boxes(clip, camera, aircraft)
    rows = np.arange(warm, warm + len(chosen))
    truth = pd.DataFrame({"frame": rows, "camera_id": camera_id, "dtt_nm": clip.dtt_nm[rows],
                          "visible": visible[rows].astype(bool), "true_x_px": boxes[rows, 0],
                          "true_y_px": boxes[rows, 1], "true_w_px": boxes[rows, 2], "true_h_px": boxes[rows, 3]})
    return box_size_errors(truth, np.array(chosen))


@pytest.fixture(scope="module")
def dawn():
    return _rendered_widths("06:00", 3.0, "wsss-cam1")


def test_dawn_box_spans_the_wings_not_the_landing_lights(dawn):
    assert len(dawn) == 8, "the aircraft is found and chosen in every scored frame"
    assert abs(float(np.median(dawn["w_err_px"]))) < WIDTH_BOUND_PX, dawn[["true_w_px", "w_err_px"]]
    table = size_bias_table(dawn, ())
    row = table[table["bin_nm"] == "all"].iloc[0]
    assert row["n"] == 8 and abs(row["w_rel_median"]) < WIDTH_BOUND_PX / 20.0  # ~26 px wide at 3 NM


def test_without_the_lights_span_rule_the_dawn_box_is_the_lights(dawn):
    """The same frames with the rule off: the box shrinks to the lights, far outside the bound (so the bound
    catches a regression of the rule, or of anything that narrows the dawn box)."""
    lights = _rendered_widths("06:00", 3.0, "wsss-cam1", {"lights_span_ratio": 0.0})
    assert float(np.median(lights["w_err_px"])) < -3 * WIDTH_BOUND_PX
    assert float(np.median(lights["true_w_px"] - dawn["true_w_px"])) == 0.0  # the same frames


def test_size_errors_keep_only_boxes_on_the_aircraft_and_bin_them():
    from towerkit.detect.box_errors import size_bias_markdown

    truth = pd.DataFrame({"frame": range(5), "camera_id": "c", "dtt_nm": [3.0, 3.5, 5.0, 9.0, 9.5],
                          "visible": [True, True, True, True, False], "true_x_px": 100.0, "true_y_px": 50.0,
                          "true_w_px": [20.0, 20.0, 16.0, 10.0, 10.0], "true_h_px": 6.0})
    chosen = np.array([[100.5, 50.0, 18.0, 6.5],     # on the aircraft: -2 px (-10 %)
                       [101.0, 50.0, 22.0, 5.5],     # +2 px
                       [np.nan] * 4,                  # none chosen
                       [130.0, 50.0, 10.0, 6.0],     # 30 px off a 10 px box: not the aircraft
                       [100.0, 50.0, 9.0, 6.0]])     # not visible
    errors = box_size_errors(truth, chosen)
    assert errors["frame"].tolist() == [0, 1] and errors["bin_nm"].tolist() == ["(2,4]", "(2,4]"]
    np.testing.assert_allclose(errors["w_err_px"], [-2.0, 2.0])
    np.testing.assert_allclose(errors["w_rel"], [-0.1, 0.1])
    table = size_bias_table(errors.assign(time="t"))
    row = table[table["bin_nm"] == "(2,4]"].iloc[0]
    assert row["n"] == 2 and row["w_bias_median_px"] == 0.0 and row["w_mad_px"] == 2.0 and row["h_iqr_px"] == 0.5
    assert "| t | 4 NM | 2 |" in size_bias_markdown(table)
    with pytest.raises(ValueError, match="chosen boxes"):
        box_size_errors(truth, chosen[:2])
