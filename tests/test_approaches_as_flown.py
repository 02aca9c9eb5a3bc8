"""Approaches as flown (issue 17 item 1): the two families, flight-technical error, fixed offsets, speeds, wind and
crab, reproducibility, and datasets written before heading_deg existed."""

from __future__ import annotations

import json
import math
import re
import sys

import numpy as np
import pandas as pd
import pytest
import yaml

from towerkit.camera import CameraModel
from towerkit.data import load_dataset
from towerkit.evaluate.leakage import refuse_seen_test_scenarios
from towerkit.errors import DataError
from towerkit.geo import METRES_PER_NM, RunwayFrame
from towerkit.sim.flight.aircraft import KNOTS_PER_MPS, aircraft_type
from towerkit.sim.flight.fte import FlightTechnicalError
from towerkit.sim.flight.scenarios import APPROACH_PARAMETERS, trajectory_rng
from towerkit.sim.flight.trajectory import GRAVITY_MPS2, ApproachConfig, ApproachParameters, Trajectory, fly_approach, simulate_approach
from towerkit.sim.observation.dataset import DatasetConfig, generate_dataset, stored_trajectory
from towerkit.sim.observation.observe import observe_boxes
from towerkit.train.split import ScenarioSplit, fit_scenario_records

from .sim_helpers import calm_intercept, independent_boxes

#: Straight-in with nothing random but the start speed: the guided path is the centreline and the glide path.
EXACT = dict(
    family="straight_in", lateral_fte_m=(0.0, 0.0), vertical_fte_m=(0.0, 0.0), lateral_fte_floor_m=0.0,
    vertical_fte_floor_m=0.0, lateral_wander_m=0.0, vertical_wander_m=0.0, headwind_kt=(0.0, 0.0),
    crosswind_kt=(0.0, 0.0), approach_speed_model="type_default",
)


def fly(airport, config: ApproachConfig, seed: int, runway: str = "02L") -> tuple[Trajectory, ApproachParameters]:
    return fly_approach(airport, runway, config, trajectory_rng(seed))


def window_descent_mps(t: Trajectory, seconds: float, fps: float) -> np.ndarray:
    """Mean descent rate over every `seconds` window (positive = descending)."""
    k = int(round(seconds * fps))
    return (t.up_m[:-k] - t.up_m[k:]) / seconds


def test_fte_grows_with_distance_and_stays_within_its_bound(wsss):
    config = ApproachConfig(fps=2.0, family="straight_in", lateral_wander_m=0.0, vertical_wander_m=0.0,
                            headwind_kt=(0.0, 0.0), crosswind_kt=(0.0, 0.0))
    frame = RunwayFrame.of(wsss, "02L")
    far, near = [], []
    for seed in range(40):
        t, p = fly(wsss, config, seed)
        distance = -t.along_m
        # Guided straight in: cross is the FTE alone, up minus the glide path the vertical FTE alone.
        vertical = t.up_m - frame.glide_path_up_m(t.along_m)
        for error, sigma_10, floor in ((t.cross_m, p.lateral_fte_m, 3.0), (vertical, p.vertical_fte_m, 1.0)):
            model = FlightTechnicalError(sigma_10, floor, config.fte_bias_share, 0.0, np.zeros(4), np.zeros(4))
            assert np.all(np.abs(error) <= model.bound * model.sigma_m(distance) + 1e-6)
        assert config.lateral_fte_m[0] <= p.lateral_fte_m <= config.lateral_fte_m[1]
        assert config.vertical_fte_m[0] <= p.vertical_fte_m <= config.vertical_fte_m[1]
        far.append(t.cross_m[(t.dtt_nm > 8.5) & (t.dtt_nm < 9.5)])
        near.append(t.cross_m[distance < 0.5 * METRES_PER_NM])
    rms_far = float(np.sqrt(np.mean(np.concatenate(far) ** 2)))
    rms_near = float(np.sqrt(np.mean(np.concatenate(near) ** 2)))
    expected_far = math.sqrt(np.mean(np.linspace(10.0, 60.0, 101) ** 2)) * 8.0 / 10.0  # ~8 NM from the threshold
    assert 0.5 * expected_far < rms_far < 1.6 * expected_far
    assert rms_near < 6.0 and rms_far > 5.0 * rms_near


def test_fte_sigma_is_proportional_far_out_with_a_floor():
    fte = FlightTechnicalError(40.0, 3.0, 0.4, 1.0, np.array([1 / 100.0] * 4), np.zeros(4))
    assert fte.sigma_m(0.0) == pytest.approx(3.0)
    assert fte.sigma_m(10.0 * METRES_PER_NM) == pytest.approx(math.hypot(40.0, 3.0))
    assert fte.sigma_m(5.0 * METRES_PER_NM) == pytest.approx(math.hypot(20.0, 3.0))
    # The varying part has unit variance (time average over many periods), the bias part is constant.
    t = np.arange(0.0, 200000.0, 1.0)
    rng = np.random.default_rng(0)
    varying = FlightTechnicalError(1.0, 0.0, 0.0, 0.0, 1.0 / rng.uniform(80, 480, 4), rng.uniform(0, 6.28, 4))
    assert np.var(varying.unit(t)) == pytest.approx(1.0, rel=0.05)


@pytest.mark.parametrize("family", ["intercept", "straight_in"])
def test_the_path_is_smooth_no_acceleration_jumps(wsss, family):
    fps = 30.0
    for seed in (1, 2):
        t, _ = fly(wsss, ApproachConfig(family=family, fps=fps), seed)
        for axis in (t.along_m, t.cross_m, t.up_m):
            acceleration = np.diff(axis, 2) * fps**2
            jerk = np.diff(acceleration) * fps
            assert np.abs(acceleration).max() < GRAVITY_MPS2 * math.tan(math.radians(25.0)) + 0.5  # bank-limited
            assert np.abs(jerk).max() < 2.0  # m/s^3: acceleration changes gradually, never in a step
        dt = 1.0 / fps
        assert np.abs(np.diff(t.bank_deg)).max() <= 7.0 * dt  # roll rate below 7 deg/s
        assert np.abs(np.diff(t.pitch_deg)).max() <= 1.0 * dt


def test_straight_in_never_levels_off_and_intercepts_do(wsss):
    fps = 5.0
    for seed in range(20):
        straight, p = fly(wsss, ApproachConfig(family="straight_in", fps=fps), seed)
        assert p.family == "straight_in"
        assert window_descent_mps(straight, 20.0, fps).min() > 1.5
        assert abs(straight.cross_m[0]) < 3.0 * 60.0  # no capture: the start is the FTE alone
        intercept, p = fly(wsss, ApproachConfig(family="intercept", fps=fps), seed)
        assert p.family == "intercept"
        assert np.abs(window_descent_mps(intercept, 20.0, fps)).min() < 1.0  # the level segment at the FAP


def test_mixed_draws_both_families_at_the_given_fraction(wsss):
    families = [fly(wsss, ApproachConfig(fps=1.0, straight_in_fraction=0.25), seed)[1].family for seed in range(40)]
    share = families.count("straight_in") / len(families)
    assert 0.1 <= share <= 0.45
    none = {fly(wsss, ApproachConfig(fps=1.0, straight_in_fraction=0.0), seed)[1].family for seed in range(5)}
    assert none == {"intercept"}


@pytest.mark.parametrize("family", ["intercept", "straight_in"])
def test_fixed_offsets_are_held_over_the_whole_approach(wsss, family):
    nominal, _ = fly(wsss, ApproachConfig(family=family, fps=5.0), 7)
    shifted, _ = fly(wsss, ApproachConfig(family=family, fps=5.0, lateral_offset_m=30.0, vertical_offset_m=-15.0), 7)
    np.testing.assert_array_equal(shifted.along_m, nominal.along_m)
    np.testing.assert_allclose(shifted.cross_m - nominal.cross_m, 30.0, atol=1e-9)
    np.testing.assert_allclose(shifted.up_m - nominal.up_m, -15.0, atol=1e-9)


def test_offsets_of_an_fte_free_straight_in_are_exact(wsss):
    t, _ = fly(wsss, ApproachConfig(**EXACT, fps=5.0, lateral_offset_m=-40.0, vertical_offset_m=12.0), 3)
    frame = RunwayFrame.of(wsss, "02L")
    np.testing.assert_allclose(t.cross_m, -40.0, atol=1e-9)
    np.testing.assert_allclose(t.up_m - frame.glide_path_up_m(t.along_m), 12.0, atol=1e-9)


def test_speed_offset_and_headwind_shift_ground_speed(wsss):
    v_app = aircraft_type("B738").approach_speed_kt
    base = dict(EXACT, fps=5.0, start_speed_kt=(190.0, 190.0))
    calm, _ = fly(wsss, ApproachConfig(**base), 4)
    fast, _ = fly(wsss, ApproachConfig(**base, speed_offset_kt=20.0), 4)
    windy, p = fly(wsss, ApproachConfig(**{**base, "headwind_kt": (12.0, 12.0)}), 4)
    assert p.headwind_kt == pytest.approx(12.0)
    assert calm.gs_mps[0] * KNOTS_PER_MPS == pytest.approx(190.0, abs=0.05)
    assert calm.gs_mps[-1] * KNOTS_PER_MPS == pytest.approx(v_app, abs=0.05)
    for k in (0, -1):
        assert (fast.gs_mps[k] - calm.gs_mps[k]) * KNOTS_PER_MPS == pytest.approx(20.0, abs=0.05)
        assert (calm.gs_mps[k] - windy.gs_mps[k]) * KNOTS_PER_MPS == pytest.approx(12.0, abs=0.05)
    assert len(windy) > len(calm) > len(fast)  # slower over the ground, more samples to the threshold


def test_default_speeds_are_those_of_real_traffic(wsss):
    kind = aircraft_type("B738")
    starts, ends = [], []
    for seed in range(10):
        t, p = fly(wsss, ApproachConfig(fps=1.0), seed)
        airspeed_start = t.gs_mps[0] * KNOTS_PER_MPS + p.headwind_kt
        airspeed_end = t.gs_mps[-1] * KNOTS_PER_MPS + p.headwind_kt
        starts.append(airspeed_start)
        ends.append(airspeed_end)
    assert 165.0 <= min(starts) and max(starts) <= 212.0
    assert kind.approach_speed_min_kt - 1.0 <= min(ends) and max(ends) <= kind.approach_speed_max_kt + 1.0
    assert kind.approach_speed_min_kt < kind.approach_speed_kt < kind.approach_speed_max_kt


@pytest.mark.parametrize("crosswind_kt", [15.0, -10.0])
def test_crosswind_crabs_into_the_wind(wsss, crosswind_kt):
    config = ApproachConfig(**{**EXACT, "crosswind_kt": (crosswind_kt, crosswind_kt)}, fps=5.0, start_speed_kt=(180.0, 180.0))
    t, p = fly(wsss, config, 9)
    assert p.crosswind_kt == pytest.approx(crosswind_kt)
    crab = (t.heading_deg - t.track_deg + 180.0) % 360.0 - 180.0
    v_app = aircraft_type("B738").approach_speed_kt
    # Wind towards +cross (from the left): the nose points left of the track, heading < track.
    assert crab[0] == pytest.approx(-math.degrees(math.asin(crosswind_kt / 180.0)), abs=0.1)
    assert crab[-1] == pytest.approx(-math.degrees(math.asin(crosswind_kt / v_app)), abs=0.1)
    assert np.all(np.sign(crab) == -np.sign(crosswind_kt))
    # The ground track stays on the centreline: the crab, not the track, absorbs the wind.
    course = wsss.runway("02L").course_deg
    assert np.all(np.abs((t.track_deg - course + 180.0) % 360.0 - 180.0) < 0.3)
    np.testing.assert_allclose(t.cross_m, 0.0, atol=1e-9)


def test_crab_follows_the_guided_track_with_fte_on(wsss):
    config = ApproachConfig(family="straight_in", headwind_kt=(0.0, 0.0), crosswind_kt=(12.0, 12.0), fps=5.0,
                            approach_speed_model="type_default", start_speed_kt=(180.0, 180.0))
    t, _ = fly(wsss, config, 5)
    crab = (t.heading_deg - t.track_deg + 180.0) % 360.0 - 180.0
    assert crab[-1] == pytest.approx(-math.degrees(math.asin(12.0 / aircraft_type("B738").approach_speed_kt)), abs=0.1)
    assert np.all(crab < -3.0)


def test_the_camera_sees_the_crab(registry, wsss):
    """Real observation: the box is the box of the aircraft yawed to its heading (independent pyproj route), and
    differs from the box at yaw = track by what the crab turns."""
    config = ApproachConfig(**{**EXACT, "crosswind_kt": (15.0, 15.0)}, fps=5.0)
    t, _ = fly(wsss, config, 2)
    near = t.slice(len(t) - 200, None, 10)  # the last ~40 s, where the aircraft is large in the image
    unyawed = Trajectory(**{**near.columns(), "heading_deg": near.track_deg})
    aircraft = aircraft_type("B738")
    changed = 0.0
    for camera_id in ("wsss-cam1", "wsss-cam2"):
        camera = CameraModel.from_descriptor(registry.camera(camera_id), wsss)
        boxes, visible = observe_boxes(near, camera, aircraft)
        assert visible.sum() >= 10
        seen = near.slice(0, int(visible.sum()))  # the aircraft leaves the image only at the very end
        assert visible[: len(seen)].all()
        expected = independent_boxes(seen.lat_deg, seen.lon_deg, seen.h_ell_m, seen.heading_deg, seen.pitch_deg,
                                     seen.bank_deg, np.asarray(aircraft.box_points_body()), camera)
        np.testing.assert_allclose(boxes[: len(seen)], expected, atol=1e-6)
        plain, _ = observe_boxes(unyawed, camera, aircraft)
        width, plain_width = boxes[: len(seen), 2], plain[: len(seen), 2]
        changed = max(changed, float(np.max(np.abs(width - plain_width) / plain_width)))
    assert changed > 0.01  # a 6 deg crab changes the box width by more than 1 %
    calm, _ = fly(wsss, ApproachConfig(**EXACT, fps=5.0), 2)
    np.testing.assert_array_equal(calm.heading_deg, calm.track_deg)  # no wind: no crab


def test_same_seed_same_approach(wsss):
    a = fly(wsss, ApproachConfig(fps=2.0), 123)
    b = fly(wsss, ApproachConfig(fps=2.0), 123)
    c = fly(wsss, ApproachConfig(fps=2.0), 124)
    assert a[1] == b[1] and a[1] != c[1]
    for name, values in a[0].columns().items():
        np.testing.assert_array_equal(values, b[0].columns()[name])
    assert not np.array_equal(a[0].cross_m[:10], c[0].cross_m[:10])
    assert tuple(f for f in ApproachParameters.__dataclass_fields__) == APPROACH_PARAMETERS
    # simulate_approach is the same flight
    np.testing.assert_array_equal(simulate_approach(wsss, "02L", ApproachConfig(fps=2.0), trajectory_rng(123)).up_m, a[0].up_m)


def test_calm_intercept_matches_the_nominal_guidance(wsss):
    """The FTE-free, windless intercept is the first simulator's nominal approach: on the centreline by 2 NM."""
    t, p = fly(wsss, calm_intercept(fps=5.0, lateral_wander_m=0.0), 0)
    assert p == ApproachParameters("intercept", 0.0, 0.0, 0.0, 0.0)
    assert np.abs(t.cross_m[t.dtt_nm < 2.0]).max() < 1.0


@pytest.fixture(scope="module")
def small_dataset(registry, wsss, tmp_path_factory):
    out = tmp_path_factory.mktemp("as-flown")
    config = DatasetConfig(n_scenarios=5, seed=3, approach=ApproachConfig(fps=1.0), max_seconds=30.0)
    generate_dataset(wsss, "02L", [registry.camera("wsss-cam1")], config, out)
    return out


def test_scenarios_record_the_approach_draws(small_dataset, wsss):
    dataset = load_dataset(small_dataset)
    table = dataset.scenarios.set_index("scenario_id")
    config = ApproachConfig(fps=1.0)
    for scenario_id, row in table.iterrows():
        _, p = fly(wsss, config, int(row["seed"]))
        assert row["family"] == p.family
        for name in APPROACH_PARAMETERS[1:]:
            assert row[name] == pytest.approx(getattr(p, name), abs=1e-4)
    truth = dataset.truth
    crab = (truth["heading_deg"] - truth["track_deg"] + 180.0) % 360.0 - 180.0
    assert (crab.abs() > 0.1).any()


def test_a_dataset_written_before_heading_deg_still_loads(small_dataset, tmp_path):
    old = tmp_path / "old"
    old.mkdir()
    for name in ("manifest.json", "boxes.csv"):
        (old / name).write_bytes((small_dataset / name).read_bytes())
    truth = pd.read_csv(small_dataset / "truth.csv", dtype={"scenario_id": str})
    truth.drop(columns=["heading_deg"]).to_csv(old / "truth.csv", index=False)
    scenarios = pd.read_csv(small_dataset / "scenarios.csv", dtype={"scenario_id": str})
    scenarios.drop(columns=list(APPROACH_PARAMETERS)).to_csv(old / "scenarios.csv", index=False)
    dataset = load_dataset(old)
    np.testing.assert_array_equal(dataset.truth["heading_deg"].to_numpy(), dataset.truth["track_deg"].to_numpy())
    assert set(dataset.scenarios["family"]) == {"intercept"}
    assert (dataset.scenarios["crosswind_kt"] == 0.0).all()
    trajectory = stored_trajectory(dataset, dataset.scenario_ids()[0])
    np.testing.assert_array_equal(trajectory.heading_deg, trajectory.track_deg)
    # Only the legacy columns may be missing: any other gap is still refused.
    truth.drop(columns=["heading_deg", "bank_deg"]).to_csv(old / "truth.csv", index=False)
    with pytest.raises(DataError, match="truth.csv: columns must be"):
        load_dataset(old)


def test_leakage_check_refuses_a_seen_approach_and_accepts_a_controlled_twin(small_dataset, tmp_path):
    dataset = load_dataset(small_dataset)
    ids = dataset.scenario_ids()
    split = ScenarioSplit(train=tuple(ids), val=(), test=())
    seen = {"fit_scenarios": fit_scenario_records(dataset.scenarios, split)}
    assert all(r["family"] in ("intercept", "straight_in") for r in seen["fit_scenarios"])
    test = dataset.scenarios.assign(split="test")
    with pytest.raises(DataError, match="has the seed of training scenario"):
        refuse_seen_test_scenarios(tmp_path, seen, test, small_dataset)
    reseeded = test.assign(seed=test["seed"] + 1)  # same start and draws, another seed: still the same approach
    with pytest.raises(DataError, match="has the start"):
        refuse_seen_test_scenarios(tmp_path, seen, reseeded, small_dataset)
    other_wind = reseeded.assign(crosswind_kt=reseeded["crosswind_kt"] + 1.0)  # same start point, other flight
    refuse_seen_test_scenarios(tmp_path, seen, other_wind, small_dataset)
    legacy = {"fit_scenarios": [{k: v for k, v in r.items() if k not in APPROACH_PARAMETERS} for r in seen["fit_scenarios"]]}
    with pytest.raises(DataError, match="has the start"):  # a run from before the draws: the start alone decides
        refuse_seen_test_scenarios(tmp_path, legacy, other_wind, small_dataset)


def simulate_cli(tmp_path, monkeypatch, *args: str) -> None:
    """`towerkit simulate` in-process through the console entry point (errors -> one stderr line per problem, exit 2)."""
    from towerkit.cli.main import main

    monkeypatch.setattr(sys, "argv", ["towerkit", "simulate", "--airport", "WSSS", "--runway", "02L", "--scenarios", "2",
                                      "--max-seconds", "1", "--cameras", "wsss-cam1", "--out", str(tmp_path / "d"), *args])
    main()


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_simulate_flies_the_approach_file(tmp_path, monkeypatch, suffix):
    fields = {"family": "straight_in", "lateral_offset_m": 25.0, "crosswind_kt": [10.0, 10.0], "headwind_kt": [0.0, 0.0]}
    path = tmp_path / f"approach{suffix}"
    path.write_text(json.dumps(fields) if suffix == ".json" else yaml.safe_dump(fields), encoding="utf-8")
    with pytest.raises(SystemExit) as exit_:
        simulate_cli(tmp_path, monkeypatch, "--approach", str(path))
    assert exit_.value.code in (None, 0)
    dataset = load_dataset(tmp_path / "d")
    approach = ApproachConfig.model_validate(dataset.manifest["approach"])
    assert approach.family == "straight_in" and approach.lateral_offset_m == 25.0 and approach.fps == 30.0
    assert set(dataset.scenarios["family"]) == {"straight_in"}
    crab = (dataset.truth["heading_deg"] - dataset.truth["track_deg"] + 180.0) % 360.0 - 180.0
    assert (crab < -2.0).all()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("straight_in_fraction: 1.5\n", r"approach.yaml:1:\d+: straight_in_fraction: Input should be less than or equal to 1"),
        ("famliy: straight_in\n", r"approach.yaml:1:1: famliy: unknown key"),
        ("crosswind_kt: [10, -10]\n", r"approach.yaml:1:\d+: crosswind_kt: a range must be two finite numbers"),
        ("fps: 25\n", r"approach.yaml: fps: set by the cameras' frame rate"),
        ("- 1\n", r"approach.yaml:1:1: \(document\): expected a mapping"),
    ],
)
def test_a_bad_approach_file_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, text, message):
    path = tmp_path / "approach.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SystemExit) as exit_:
        simulate_cli(tmp_path, monkeypatch, "--approach", str(path))
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and re.search(message, lines[0]), lines
    assert not (tmp_path / "d").exists()
