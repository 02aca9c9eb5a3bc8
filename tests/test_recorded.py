"""Recorded data (docs/DATASET.md "Recorded data"): a simulated dataset written as a recording (barometric altitude
with a QNH, ADS-B-like truth at 1 Hz) and scored through `towerkit evaluate --recorded` gives the simulator path's
Table II within the interpolation error; QNH handling with the real ISA formula; bad rows exit 2 naming file and row;
truth gaps are refused, not extrapolated."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from towerkit.data import load_dataset
from towerkit.errors import DataError, TowerkitError
from towerkit.geo import RunwayFrame
from towerkit.recorded import (
    RecordingWriteConfig,
    align_recording,
    load_recording,
    msl_to_pressure_altitude_ft,
    pressure_altitude_to_msl_m,
    write_recording,
)
from towerkit.recorded.altitude import ISA_LAPSE_K_PER_M, ISA_T0_K
from towerkit.sim.flight.trajectory import ApproachConfig
from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset

from .evaluate_helpers import CAMERAS, registry, train_tiny_run
from .test_evaluate_report import towerkit  # noqa: F401  (the in-process CLI runner)

FPS = 2.0
SURVEILLANCE_HZ = 1.0
APPROACH = ApproachConfig(fps=FPS, start_dtt_nm=9.99)  # no frame on the 10 NM bin edge
#: Linear interpolation between samples dt apart is off by at most a_max dt^2 / 8. Horizontally the simulated aircraft
#: accelerates at most g tan(max bank) sideways (coordinated turn) and decelerates well under 0.5 m/s^2 along its
#: track; dt = 1 / SURVEILLANCE_HZ. Lat/lon are written with 9 decimals (0.1 mm), as truth.csv stores them.
A_MAX_MPS2 = math.hypot(9.80665 * math.tan(math.radians(APPROACH.max_bank_deg)), 0.5)
INTERPOLATION_BOUND_M = A_MAX_MPS2 * (1.0 / SURVEILLANCE_HZ) ** 2 / 8.0 + 1e-3


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """6 whole approaches at 2 fps over two times of day: 4 train (1 validation), 2 test."""
    out = tmp_path_factory.mktemp("recorded") / "data"
    reg = registry()
    config = DatasetConfig(n_scenarios=6, times_of_day=("06:00", "12:00"), approach=APPROACH)
    generate_dataset(reg.airport("WSSS"), "02L", [reg.camera(c) for c in CAMERAS], config, out)
    return out


@pytest.fixture(scope="module")
def run_dir(dataset, tmp_path_factory) -> Path:
    return train_tiny_run(dataset, tmp_path_factory.mktemp("recorded") / "run", samples_per_epoch=4096)


@pytest.fixture(scope="module")
def recording(dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("recorded") / "rec"
    write_recording(dataset, out, RecordingWriteConfig(qnh_hpa=1021.0, utc_offset_hours=8.0,
                                                       surveillance_hz=SURVEILLANCE_HZ))
    return out


def frame_of() -> RunwayFrame:
    return RunwayFrame.of(registry().airport("WSSS"), "02L")


def copy_recording(source: Path, target: Path) -> Path:
    target.mkdir(parents=True)
    for name in ("recording.yaml", "detections.csv", "surveillance.csv"):
        (target / name).write_bytes((source / name).read_bytes())
    return target


def dataset_truth(dataset: Path) -> pd.DataFrame:
    keys = load_dataset(dataset).frame_keys
    return keys.set_index([keys["scenario_id"].astype(str), keys["frame"]])


# --- the round trip ---------------------------------------------------------------------------------------------

def test_writer_output_is_the_documented_format(dataset, recording):
    detections = pd.read_csv(recording / "detections.csv")
    surveillance = pd.read_csv(recording / "surveillance.csv", dtype={"icao24": str})
    assert list(detections.columns) == ["time_utc", "camera_id", "x_px", "y_px", "w_px", "h_px"]
    assert list(surveillance.columns) == ["time_utc", "lat_deg", "lon_deg", "alt_baro_ft", "aircraft_type", "callsign",
                                          "icao24"]
    assert detections["time_utc"].str.endswith("Z").all()
    boxes = load_dataset(dataset).boxes
    test = set(load_dataset(dataset).scenario_ids("test"))
    assert len(detections) == int(((boxes["detected"] == 1) & boxes["scenario_id"].isin(test)).sum())
    # 1 Hz truth at 2 fps: about every second frame, not every frame
    truth = load_dataset(dataset).truth
    n_test_frames = int(truth["scenario_id"].isin(test).sum())
    assert n_test_frames / 2 <= len(surveillance) <= n_test_frames / 2 + 2 * len(test)
    meta = yaml.safe_load((recording / "recording.yaml").read_text())
    assert meta["qnh_hpa"] == 1021.0 and meta["altitude"] == "barometric" and meta["cameras"] == list(CAMERAS)


def test_heights_at_surveillance_samples_come_back_through_qnh(dataset, recording):
    """Where a frame-set falls on a surveillance sample (no interpolation), the height recovered from the pressure
    altitude and the QNH is the truth's to the 0.1 ft the altitude is written with."""
    aligned = align_recording(load_recording(recording), frame_of(), notify=pytest.fail)
    truth = dataset_truth(dataset).loc[list(zip(aligned.approach.tolist(), aligned.frame.tolist()))]
    on_sample = aligned.frame % 2 == 0
    assert on_sample.sum() > 100
    dh = aligned.h_ell_m[on_sample] - truth["h_ell_m"].to_numpy()[on_sample]
    assert np.abs(dh).max() <= 0.05 * 0.3048 * 1.01 + 1e-4
    assert aligned.drops.total == 0 and len(aligned) == aligned.n_frame_sets


def test_recorded_evaluation_matches_the_simulator_path(dataset, run_dir, recording, tmp_path, monkeypatch, capsys):
    """Same frames, same boxes, same model: only the truth differs (interpolated ADS-B instead of the simulator's),
    so every per-frame error moves by at most the interpolation bound and so does every per-bin mean, median and
    p95 (each is monotone and shifts with its samples); std by at most bound * sqrt(n / (n - 1))."""
    flags = ("--no-baselines", "--no-robustness")
    code, _, err = towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--data", str(dataset),
                            "--out", str(tmp_path / "sim"), "--no-bound", *flags)
    assert code == 0, err
    code, out, err = towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--recorded", str(recording),
                              "--out", str(tmp_path / "rec"), *flags)
    assert code == 0, err
    assert "warning" not in err  # QNH given, nothing dropped
    sim = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    rec = json.loads((tmp_path / "rec" / "metrics.json").read_text())
    assert [m["method"] for m in rec["nominal"]] == [m["method"] for m in sim["nominal"]] == \
        ["learned", "learned + track filter", "learned + fixed-lag smoother (3 s delay)",
         "box EKF (coordinated turn, seeded by learned)"]
    assert rec["dataset"]["kind"] == "recording" and rec["dataset"]["dropped without truth"] == 0

    # per frame: identical predictions, truth within the bound
    p_sim = pd.read_csv(tmp_path / "sim" / "predictions.csv", dtype={"scenario_id": str}).set_index(["scenario_id", "frame"])
    p_rec = pd.read_csv(tmp_path / "rec" / "predictions.csv", dtype={"scenario_id": str}).set_index(["scenario_id", "frame"])
    assert sorted(p_rec.index) == sorted(p_sim.index) and len(p_rec) > 600
    p_sim = p_sim.loc[p_rec.index]
    np.testing.assert_allclose(p_rec["pred_lat_deg"], p_sim["pred_lat_deg"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(p_rec["pred_lon_deg"], p_sim["pred_lon_deg"], rtol=0, atol=1e-12)
    _, shift_m = _geodesic(p_rec["true_lat_deg"], p_rec["true_lon_deg"], p_sim["true_lat_deg"], p_sim["true_lon_deg"])
    assert shift_m.max() <= INTERPOLATION_BOUND_M
    assert shift_m.max() > 1e-3  # the truth really was interpolated (half the frames lie between samples)

    # per bin, the Table II statistics
    equal_bins = 0
    for method_sim, method_rec in zip(sim["nominal"], rec["nominal"]):
        for b_sim, b_rec in zip(method_sim["by_distance"], method_rec["by_distance"]):
            assert b_sim["label"] == b_rec["label"]
            if b_sim["n"] != b_rec["n"]:  # a frame within the bound of a bin edge may change bins
                near = _near_edge(p_sim, b_sim["label"], INTERPOLATION_BOUND_M)
                assert abs(b_sim["n"] - b_rec["n"]) <= near, b_sim["label"]
                continue
            equal_bins += 1
            n = b_sim["n"]
            for metric in ("euclidean_m", "along_abs_m", "cross_abs_m"):
                for stat in ("mean", "median", "p95"):
                    assert abs(b_rec[metric][stat] - b_sim[metric][stat]) <= INTERPOLATION_BOUND_M, (metric, stat)
                assert abs(b_rec[metric]["std"] - b_sim[metric]["std"]) <= INTERPOLATION_BOUND_M * math.sqrt(n / (n - 1))
    assert equal_bins >= 8  # of 2 methods x 5 bins
    assert "recording" in (tmp_path / "rec" / "report.md").read_text()


def _geodesic(lat1, lon1, lat2, lon2):
    from towerkit.geo import geodesic_inverse

    return geodesic_inverse(np.asarray(lat1), np.asarray(lon1), np.asarray(lat2), np.asarray(lon2))


def _near_edge(predictions: pd.DataFrame, label: str, bound_m: float) -> int:
    low, high = (float(v) for v in label.strip("(]").split(","))
    dtt = predictions["dtt_nm"].to_numpy()
    return int(sum((np.abs(dtt - edge) * 1852.0 <= bound_m).sum() for edge in (low, high)))


def test_bundle_scores_the_recording_like_its_run(run_dir, recording, tmp_path, monkeypatch, capsys):
    from towerkit.export import build_bundle
    from towerkit.workflows.evaluate_recorded import evaluate_recorded
    from towerkit.evaluate.suite import SuiteOptions

    bundle = build_bundle(run_dir, tmp_path / "WSSS-02L.tkb").path
    options = SuiteOptions(baselines=False, camera_missing=False, miscalibration_deg=(), track=False)
    from_run = evaluate_recorded(recording, None, {"learned": run_dir}, None, options, registry())
    from_bundle = evaluate_recorded(recording, None, {}, bundle, options, registry())
    a, b = from_run.nominal["learned"], from_bundle.nominal["learned"]
    assert np.nanmax(np.abs(a.pred_runway_m - b.pred_runway_m)) < 0.05  # ONNX vs torch (float32)
    assert a.metrics.by_distance[2].n == b.metrics.by_distance[2].n > 0


# --- QNH and altitude -------------------------------------------------------------------------------------------

def _altimeter_by_integration(pressure_hpa: float, qnh_hpa: float, steps: int = 20000) -> float:
    """The altimeter's reading, independently: integrate the hydrostatic equation dz/dp = -R T(z) / (g p) of the
    ISA column (T = T0 - L z) from the QNH at z = 0 up to `pressure_hpa` (RK4 in log p)."""
    r_over_g = 287.05287 / 9.80665
    z, x = 0.0, math.log(qnh_hpa)
    h = (math.log(pressure_hpa) - x) / steps
    f = lambda z_: -r_over_g * (ISA_T0_K - ISA_LAPSE_K_PER_M * z_)  # dz / d(ln p)
    for _ in range(steps):
        k1 = f(z)
        k2 = f(z + h * k1 / 2)
        k3 = f(z + h * k2 / 2)
        k4 = f(z + h * k3)
        z += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
    return z


@pytest.mark.parametrize("pressure_altitude_ft", [0.0, 1300.0, 2500.0])
def test_qnh_conversion_is_the_isa_altimeter(pressure_altitude_ft):
    from towerkit.recorded.altitude import pressure_at_altitude_hpa

    p = float(pressure_at_altitude_hpa(pressure_altitude_ft * 0.3048))
    for qnh in (1003.0, 1013.25, 1021.0):
        expected = _altimeter_by_integration(p, qnh)
        assert abs(float(pressure_altitude_to_msl_m(pressure_altitude_ft, qnh)) - expected) < 0.05
    assert abs(float(pressure_altitude_to_msl_m(pressure_altitude_ft, 1013.25)) - pressure_altitude_ft * 0.3048) < 1e-9
    heights = np.array([0.0, 400.0, 762.0])
    np.testing.assert_allclose(pressure_altitude_to_msl_m(msl_to_pressure_altitude_ft(heights, 1021.0), 1021.0),
                               heights, atol=1e-9)


def test_a_10_hpa_qnh_error_moves_heights_by_about_82_m(recording, tmp_path):
    """Near sea level one hPa is 27.3 ft (8.3 m) in the ISA; at the 2500 ft level of this approach slightly less."""
    one_hpa_ft = float(pressure_altitude_to_msl_m(0.0, 1014.25) - pressure_altitude_to_msl_m(0.0, 1013.25)) / 0.3048
    ten_hpa_m = float(pressure_altitude_to_msl_m(0.0, 1023.25) - pressure_altitude_to_msl_m(0.0, 1013.25))
    assert 27.2 < one_hpa_ft < 27.4 and 82.5 < ten_hpa_m < 83.0
    wrong = copy_recording(recording, tmp_path / "wrong-qnh")
    meta = yaml.safe_load((wrong / "recording.yaml").read_text())
    (wrong / "recording.yaml").write_text(yaml.safe_dump({**meta, "qnh_hpa": 1011.0}))
    right = align_recording(load_recording(recording), frame_of(), notify=pytest.fail)
    off = align_recording(load_recording(wrong), frame_of(), notify=pytest.fail)
    dh = right.h_ell_m - off.h_ell_m  # a QNH 10 hPa too low reads every height too low
    expected = pressure_altitude_to_msl_m(msl_to_pressure_altitude_ft(right.h_ell_m - 7.0, 1021.0), 1021.0) - \
        pressure_altitude_to_msl_m(msl_to_pressure_altitude_ft(right.h_ell_m - 7.0, 1021.0), 1011.0)
    np.testing.assert_allclose(dh, expected, atol=0.02)
    assert 80.0 < dh.min() and dh.max() < 83.0
    np.testing.assert_allclose(right.runway_m[:, :2], off.runway_m[:, :2], atol=1e-9)  # horizontal truth unchanged


def test_missing_qnh_warns_once_on_stderr(dataset, run_dir, tmp_path, monkeypatch, capsys):
    rec = tmp_path / "no-qnh"
    write_recording(dataset, rec, RecordingWriteConfig(write_qnh=False, utc_offset_hours=8.0))
    assert "qnh_hpa" not in yaml.safe_load((rec / "recording.yaml").read_text())
    messages: list[str] = []
    aligned = align_recording(load_recording(rec), frame_of(), notify=messages.append)
    assert len(messages) == 1 and "qnh_hpa" in messages[0] and "1013.25" in messages[0]
    assert len(aligned) > 0
    code, _, err = towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--recorded", str(rec),
                            "--out", str(tmp_path / "r"), "--no-baselines", "--no-robustness", "--no-track")
    assert code == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "qnh_hpa" in warnings[0]


def test_geometric_altitude_needs_no_qnh(dataset, recording, tmp_path):
    rec = tmp_path / "geom"
    write_recording(dataset, rec, RecordingWriteConfig(altitude="geometric", write_qnh=False, utc_offset_hours=8.0))
    geometric = align_recording(load_recording(rec), frame_of(), notify=pytest.fail)  # no warning: no QNH needed
    barometric = align_recording(load_recording(recording), frame_of(), notify=pytest.fail)
    np.testing.assert_allclose(geometric.h_ell_m, barometric.h_ell_m, atol=0.05)


# --- bad input and gaps -----------------------------------------------------------------------------------------

def _edit_line(path: Path, line: int, column: str, value: str) -> None:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[line - 1].split(",")
    cells[header.index(column)] = value
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("file, column, value, rule", [
    ("detections.csv", "w_px", "abc", "w_px is 'abc', not a finite number"),
    ("detections.csv", "h_px", "-2", "w_px and h_px must be > 0"),
    ("detections.csv", "time_utc", "2026-12-16T08:00:00", "time_utc is '2026-12-16T08:00:00', not an ISO 8601"),
    ("detections.csv", "camera_id", "cam9", "camera_id 'cam9' is not one of recording.yaml's cameras"),
    ("surveillance.csv", "lat_deg", "91", "lat_deg must be in [-90, 90]"),
    ("surveillance.csv", "alt_baro_ft", "", "alt_baro_ft is"),
])
def test_a_malformed_row_exits_2_naming_file_and_row(run_dir, recording, tmp_path, monkeypatch, capsys,
                                                      file, column, value, rule):
    bad = copy_recording(recording, tmp_path / "bad")
    _edit_line(bad / file, 7, column, value)
    code, _, err = towerkit(monkeypatch, capsys, "evaluate", "--model", str(run_dir), "--recorded", str(bad),
                            "--out", str(tmp_path / "r"))
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert f"{bad / file}: row 7: {rule}" in lines[0]
    assert not (tmp_path / "r").exists()


def test_a_bad_recording_yaml_names_its_line(recording, tmp_path):
    bad = copy_recording(recording, tmp_path / "bad")
    text = (bad / "recording.yaml").read_text().replace("qnh_hpa: 1021.0", "qnh_hpa: 2021.0")
    (bad / "recording.yaml").write_text(text)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("qnh_hpa"))
    with pytest.raises(TowerkitError) as info:  # a DescriptorError: file:line:col
        load_recording(bad)
    assert f"recording.yaml:{line}:" in str(info.value) and "qnh_hpa" in str(info.value)


def test_two_boxes_of_one_camera_in_one_frame_set_are_refused(recording, tmp_path):
    bad = copy_recording(recording, tmp_path / "dup")
    lines = (bad / "detections.csv").read_text().splitlines()
    (bad / "detections.csv").write_text("\n".join([*lines[:3], lines[2], *lines[3:]]) + "\n")
    with pytest.raises(DataError, match=r"detections.csv: row 4: camera .* already has a box in this frame-set \(row 3"):
        align_recording(load_recording(bad), frame_of())


def test_truth_gaps_are_refused_not_extrapolated(recording, tmp_path):
    full = align_recording(load_recording(recording), frame_of(), notify=pytest.fail)
    gap = copy_recording(recording, tmp_path / "gap")
    table = pd.read_csv(gap / "surveillance.csv", dtype=str, keep_default_na=False)
    t = pd.to_datetime(table["time_utc"], format="ISO8601", utc=True)
    first = table["callsign"] == table["callsign"].iloc[0]
    t0 = t[first].iloc[0]
    hole = first & (t > t0 + pd.Timedelta(seconds=100)) & (t < t0 + pd.Timedelta(seconds=104))  # 3 samples: a 4 s gap
    end = first & (t > t[first].iloc[-1] - pd.Timedelta(seconds=10))  # the approach's last 10 s of truth lost
    table[~(hole | end)].to_csv(gap / "surveillance.csv", index=False)
    messages: list[str] = []
    aligned = align_recording(load_recording(gap), frame_of(), notify=messages.append)
    name = str(table["callsign"].iloc[0])
    rows = full.approach == name
    start = full.t_utc_s[rows].min()
    in_hole = rows & (full.t_utc_s > start + 100) & (full.t_utc_s < start + 104)
    last_kept = (t[first & ~(hole | end)].iloc[-1] - pd.Timestamp(0, tz="UTC")).total_seconds()
    after = rows & (full.t_utc_s > last_kept)
    assert aligned.drops.in_gap == int(in_hole.sum()) > 0
    assert aligned.drops.outside == int(after.sum()) > 0
    assert len(aligned) == len(full) - aligned.drops.total
    kept = aligned.t_utc_s[aligned.approach == name]
    assert not ((kept > start + 100) & (kept < start + 104)).any() and kept.max() <= last_kept
    assert len(messages) == 1 and "never extrapolated" in messages[0]


def test_epoch_seconds_and_unsynchronised_cameras(recording, tmp_path):
    """time_utc may be Unix epoch seconds; a camera whose clock is 4 ms late still joins its frame-set (tolerance
    10 ms), and the frame-set's time is the mean of its rows'."""
    full = align_recording(load_recording(recording), frame_of(), notify=pytest.fail)
    other = copy_recording(recording, tmp_path / "epoch")
    for name in ("detections.csv", "surveillance.csv"):
        table = pd.read_csv(other / name, dtype=str, keep_default_na=False)
        seconds = (pd.to_datetime(table["time_utc"], format="ISO8601", utc=True) - pd.Timestamp(0, tz="UTC")).dt.total_seconds()
        if name == "detections.csv":
            seconds = seconds + np.where(table["camera_id"] == CAMERAS[1], 0.004, 0.0)
        table["time_utc"] = [f"{s:.6f}" for s in seconds]
        table.to_csv(other / name, index=False)
    shifted = align_recording(load_recording(other), frame_of(), notify=pytest.fail)
    assert shifted.n_frame_sets == full.n_frame_sets and len(shifted) == len(full)
    both = shifted.detected.all(axis=1)
    np.testing.assert_allclose((shifted.t_utc_s - full.t_utc_s)[both], 0.002, atol=1e-5)
    np.testing.assert_array_equal(shifted.detected, full.detected)


def test_simulate_recorded_out_writes_the_test_split_as_a_recording(tmp_path, monkeypatch, capsys):
    """`towerkit simulate --recorded-out` at the cameras' 30 fps: truth at 1 Hz (every 30th frame and the last one),
    every detected frame aligned, one approach per test scenario at its local time of day."""
    data, rec = tmp_path / "data", tmp_path / "rec"
    code, out, err = towerkit(monkeypatch, capsys, "simulate", "--scenarios", "10", "--max-seconds", "4", "--out",
                              str(data), "--cameras", ",".join(CAMERAS), "--recorded-out", str(rec),
                              "--utc-offset-hours", "8")
    assert code == 0, err
    assert f"wrote the test scenarios as a recording to {rec}" in out
    recording = load_recording(rec)
    assert len(recording.surveillance) == 5 * 5  # frames 0, 30, 60, 90 and the last (119) of each test approach
    aligned = align_recording(recording, frame_of(), notify=pytest.fail)
    dataset = load_dataset(data)
    test = dataset.scenarios[dataset.scenarios["split"] == "test"]
    assert sorted(set(aligned.approach.tolist())) == sorted(test["scenario_id"])
    assert sorted(set(aligned.time_of_day.tolist())) == sorted(test["time_of_day"])
    detected_frames = dataset.boxes[dataset.boxes["scenario_id"].isin(test["scenario_id"]) & (dataset.boxes["detected"] == 1)]
    assert len(aligned) == aligned.n_frame_sets == len(detected_frames.groupby(["scenario_id", "frame"]))
