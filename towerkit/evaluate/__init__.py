"""Evaluation: the paper's metrics (Table II, MAPE), classical baselines, the per-frame Cramer-Rao bound, robustness
runs, and the report directory (report.md, metrics.json, PNG figures). No torch: learned models enter as
`towerkit.positioning.Positioner`s (boxes, detected -> runway metres); `towerkit.workflows.evaluate_runs` loads a trained
run. Every method is scored on its runway metres; WGS84 is computed once per method, for the report's latitude and
longitude columns, the Euclidean (geodesic) error and MAPE.

Example (baselines and the bound on a dataset's test scenarios)::

    from towerkit.descriptors import Registry
    from towerkit.evaluate import SuiteOptions, load_eval_set, run_suite, write_report_dir
    from towerkit.workflows.evaluate_runs import geometry_of

    samples, dataset = load_eval_set("data/wsss", split="test")
    geometry = geometry_of(dataset, Registry.default())
    output = run_suite(geometry, samples, positioners={}, options=SuiteOptions(noise_factor=None))
    for row in output.report.bound:
        print(row.label, row.horizontal_rms_m)
    write_report_dir("report/", output)

Hand-built metrics (a prediction 100 m further down the centreline)::

    import numpy as np
    from towerkit.evaluate import position_errors, predicted_geodetic
    from towerkit.geo import RunwayFrame

    frame = RunwayFrame.of(Registry.default().airport("WSSS"), "02L")
    lat, lon, h = frame.runway_to_geodetic(-9000.0, 0.0, 480.0)             # the truth
    pred_m = np.array([[-8900.0, 0.0]])                                      # a method's along, cross (m)
    pred_lat, pred_lon, _ = predicted_geodetic(frame, pred_m, [480.0])
    errors = position_errors(frame, [lat], [lon], [h], pred_m, pred_lat, pred_lon)
    errors.along_m, errors.cross_m, errors.euclidean_m   # ~[100.], ~[0.], ~[100.] (runway frame, geodesic)

Importing this package loads numpy, pandas, pydantic and pyproj only: OpenCV loads when a projector is built,
matplotlib when a figure is drawn.
"""

from towerkit.evaluate.baselines import LeastSquaresConfig, LeastSquaresEstimate, least_squares_position
from towerkit.evaluate.bound import BoundBin, FrameBound, cramer_rao_bound, summarise_bound
from towerkit.evaluate.accuracy import (
    GroupMetrics,
    MethodMetrics,
    MethodResult,
    PositionErrors,
    mape_pct,
    position_errors,
    predicted_geodetic,
    score,
)
from towerkit.evaluate.output import write_report_dir
from towerkit.evaluate.paper import PAPER_MAPE_PCT, PAPER_TABLE_II, PaperRow
from towerkit.camera.box_projection import Attitude, BoxProjector
from towerkit.evaluate.result import ConditionResult, EvaluationReport, PaperCheck, read_report
from towerkit.evaluate.samples import EvalSet, eval_set_of, load_eval_set
from towerkit.evaluate.stats import BIN_EDGES_NM, Summary, distance_bin_index
from towerkit.evaluate.suite import GEOMETRIC, Geometry, SuiteOptions, SuiteOutput, predict_eval_set, run_suite
from towerkit.evaluate.tracking import TRACKED, tracked_result

__all__ = [
    "BIN_EDGES_NM", "GEOMETRIC", "PAPER_MAPE_PCT", "TRACKED", "PAPER_TABLE_II", "Attitude", "BoundBin", "BoxProjector",
    "ConditionResult", "EvalSet", "EvaluationReport", "FrameBound", "Geometry", "GroupMetrics", "LeastSquaresConfig",
    "LeastSquaresEstimate", "MethodMetrics", "MethodResult", "PaperCheck", "PaperRow", "PositionErrors", "Summary",
    "SuiteOptions", "SuiteOutput", "cramer_rao_bound", "distance_bin_index", "eval_set_of",
    "least_squares_position", "load_eval_set", "mape_pct", "position_errors", "predict_eval_set",
    "predicted_geodetic", "read_report", "run_suite", "score", "summarise_bound", "tracked_result",
    "write_report_dir",
]
