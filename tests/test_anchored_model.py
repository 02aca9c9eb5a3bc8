"""The geometry-anchored model (towerkit.model.geometry): rays, monocular points and their fusion against the
simulator's own observation of a flown approach (real pyproj and OpenCV), and ONNX parity of the anchored graphs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from towerkit.bundle.inference import OnnxPositioner  # noqa: E402
from towerkit.bundle.manifest import OutputSpec  # noqa: E402
from towerkit.camera import CameraModel  # noqa: E402
from towerkit.export.graphs import PARITY_ATOL, export_model, parity  # noqa: E402
from towerkit.geo import RunwayFrame, enu_to_enu_rotation  # noqa: E402
from towerkit.model import CameraShape, NetworkConfig, PositionModel  # noqa: E402
from towerkit.model.geometry import (  # noqa: E402
    fused_spread,
    GEOMETRIC_DIMS,
    CameraPose,
    GeometricFront,
    cartesian_to_runway,
    course_rotation,
    fit_effective_span_m,
    fuse_views,
    runway_to_cartesian,
)
from towerkit.sim.flight.aircraft import aircraft_type  # noqa: E402
from towerkit.sim.flight.trajectory import ApproachConfig, simulate_approach  # noqa: E402
from towerkit.sim.observation.observe import observe_boxes  # noqa: E402

CAMERAS = ("wsss-cam1", "wsss-cam2")


@pytest.fixture(scope="module")
def flown(registry, wsss):
    """One approach flown at 2 fps and its true (noise-free) boxes in both WSSS cameras."""
    trajectory = simulate_approach(wsss, "02L", ApproachConfig(fps=2.0), np.random.default_rng(3))
    aircraft = aircraft_type("B738")
    boxes, visible = [], []
    for camera_id in CAMERAS:
        b, v = observe_boxes(trajectory, CameraModel.from_descriptor(registry.camera(camera_id), wsss), aircraft)
        boxes.append(b)
        visible.append(v)
    runway_m = np.stack([trajectory.along_m, trajectory.cross_m, trajectory.up_m], axis=1)
    return np.stack(boxes, axis=1), np.stack(visible, axis=1), runway_m, trajectory.dtt_nm


def _front(registry, wsss, camera_id, flown, distorted: bool = False) -> tuple[GeometricFront, CameraPose]:
    camera = registry.camera(camera_id)
    if distorted:
        camera = camera.model_copy(update={"distortion": [-0.08, 0.02, 0.001, -0.0005, 0.0]})
    pose = CameraPose.of(camera, wsss, "02L")
    boxes, visible, runway_m, _ = flown
    slot = CAMERAS.index(camera_id)
    span = fit_effective_span_m(pose, boxes[visible[:, slot], slot], runway_m[visible[:, slot]])
    front = GeometricFront(pose)
    front.set_fit(span, (0.5, 0.5, 0.03), np.zeros(3), 5000.0)
    return front, pose


def test_cartesian_frame_plus_curvature_is_the_runway_frame(wsss):
    """The Cartesian frame (ENU at the threshold turned to the course) plus the curvature term is the runway frame."""
    frame = RunwayFrame.of(wsss, "02L")
    runway = np.array([[-18_520.0, 150.0, 980.0], [-3_000.0, -40.0, 160.0], [-500.0, 5.0, 30.0]])
    lat, lon, h = frame.runway_to_geodetic(runway[:, 0], runway[:, 1], runway[:, 2])
    from towerkit.geo import geodetic_to_enu

    enu = np.stack(geodetic_to_enu(lat, lon, h, frame.origin), axis=1)
    cartesian = enu @ course_rotation(frame).T
    converted = cartesian_to_runway(cartesian)
    assert np.allclose(converted[:, 2], runway[:, 2], atol=0.5)
    # horizontally the tangent plane is stretched by 1 + up / R (the aircraft is above the plane's origin)
    assert np.allclose(converted[:, :2], runway[:, :2] * (1.0 + runway[:, 2:] / 6.371e6), atol=0.5)
    assert np.allclose(runway_to_cartesian(cartesian_to_runway(cartesian)), cartesian)
    # without the curvature term the height would be ~27 m off at 10 NM: the term is needed
    assert abs(cartesian[0, 2] - runway[0, 2]) > 20.0


@pytest.mark.parametrize("distorted", [False, True])
def test_rays_equal_opencv_undistortion_rotated_into_the_runway_frame(registry, wsss, flown, distorted):
    front, pose = _front(registry, wsss, "wsss-cam1", flown, distorted)
    camera = registry.camera("wsss-cam1")
    if distorted:
        camera = camera.model_copy(update={"distortion": [-0.08, 0.02, 0.001, -0.0005, 0.0]})
    model = CameraModel.from_descriptor(camera, wsss)
    pixels = np.array([[10.0, 20.0, 5.0, 3.0], [960.0, 540.0, 9.0, 3.0], [1900.0, 1070.0, 30.0, 8.0]])
    with torch.no_grad():
        rays = front.rays(torch.tensor(pixels, dtype=torch.float32)).numpy()
    frame = RunwayFrame.of(wsss, "02L")
    expected = model.pixel_to_ray_enu(pixels[:, 0], pixels[:, 1]) @ enu_to_enu_rotation(model.origin, frame.origin).T
    expected = expected @ course_rotation(frame).T
    angle = np.degrees(np.arccos(np.clip((rays * expected).sum(axis=1), -1.0, 1.0)))
    assert angle.max() < 1e-4  # float32 pixels: well below a pixel (0.01 deg) at any focal length here


def test_monocular_point_lies_on_the_ray_at_the_range_the_width_gives(registry, wsss, flown):
    boxes, visible, runway_m, dtt = flown
    front, pose = _front(registry, wsss, "wsss-cam1", flown)
    rows = visible[:, 0]
    with torch.no_grad():
        geometry = front(torch.tensor(boxes[rows, 0], dtype=torch.float32)).double().numpy()
    point = geometry[:, :3] * 5000.0
    truth = runway_m[rows]
    true_range = np.linalg.norm(runway_to_cartesian(truth) - pose.position_m, axis=1)
    # the true position is on the ray, up to the box centre's offset from the aircraft's reference point (the
    # silhouette's middle is not the origin of the body axes: metres, never tens) ...
    cross_ray = np.linalg.norm(np.cross(runway_to_cartesian(truth) - pose.position_m, geometry[:, 3:6]), axis=1)
    assert cross_ray.max() < 5.0
    # ... and the width gives the range to within the effective-span approximation (a few per cent)
    predicted_range = np.linalg.norm(runway_to_cartesian(point) - pose.position_m, axis=1)
    assert np.median(np.abs(predicted_range / true_range - 1.0)) < 0.03
    # the spreads grow with range: across-ray ~ range x 0.5 px / fx
    sigma_across = np.exp(geometry[:, 6]) * 5000.0
    assert np.allclose(sigma_across, predicted_range * 0.5 / pose.camera_matrix[0, 0], rtol=1e-5)


def _stacked_geometry(registry, wsss, flown) -> tuple[torch.Tensor, np.ndarray]:
    """Both cameras' geometric features (S, 2, 9) of the frames both saw, and that frame mask."""
    boxes, visible, _, _ = flown
    both = visible.all(axis=1)
    geometry = []
    for camera_id in CAMERAS:
        front, _ = _front(registry, wsss, camera_id, flown)
        with torch.no_grad():
            geometry.append(front(torch.tensor(boxes[both, CAMERAS.index(camera_id)], dtype=torch.float32)))
    return torch.stack(geometry, dim=1), both


def test_two_views_fuse_to_far_better_than_one_on_true_boxes(registry, wsss, flown):
    """Triangulation across the two rays: the fused point beats either camera's own point (bearings vs width)."""
    _, _, runway_m, dtt = flown
    stacked, both = _stacked_geometry(registry, wsss, flown)
    used = torch.ones(int(both.sum()), 2, dtype=torch.bool)
    fused = fuse_views(stacked, used).double().numpy() * 5000.0
    alone = fuse_views(stacked, torch.tensor([[True, False]]).expand(int(both.sum()), 2)).double().numpy() * 5000.0
    error_fused = np.hypot(*(fused[:, :2] - runway_m[both, :2]).T)
    error_alone = np.hypot(*(alone[:, :2] - runway_m[both, :2]).T)
    far = dtt[both] > 5.0  # far out the width ranges poorly; the second ray fixes the range
    assert error_fused[far].mean() < 0.5 * error_alone[far].mean()
    near = dtt[both] < 4.0
    assert np.median(error_fused[near]) < 30.0  # within 4 NM on true boxes: tens of metres at most
    # one camera alone is exactly that camera's monocular point
    assert np.allclose(alone, stacked[:, 0, :3].double().numpy() * 5000.0, atol=1.0)


def test_fused_spread_is_one_view_s_cigar_or_the_much_tighter_triangulation(registry, wsss, flown):
    """One view: sqrt(along^2 + 2 across^2) of its own cigar; two views triangulate, so far tighter than along alone."""
    stacked, both = _stacked_geometry(registry, wsss, flown)
    one = torch.tensor([[True, False]]).expand(int(both.sum()), 2)
    across, along = torch.exp(stacked[:, 0, 6].double()), torch.exp(stacked[:, 0, 7].double())
    expected = torch.sqrt(along**2 + 2.0 * across**2)
    assert torch.allclose(fused_spread(stacked, one)[:, 0].double(), expected, rtol=1e-3)
    two = fused_spread(stacked, torch.ones(int(both.sum()), 2, dtype=torch.bool))[:, 0]
    assert bool((two < 0.5 * along.float()).all())


def _anchored_model(registry, wsss, flown, seed: int, anchor: str = "geometric",
                    correction_scale: str = "along_ray") -> PositionModel:
    torch.manual_seed(seed)
    network = NetworkConfig(calibration_hidden=(32, 32), feature_dim=32, lstm_hidden=32, anchor=anchor,
                            correction_scale=correction_scale)
    shapes = [CameraShape(c, 1920, 1080, pose=CameraPose.of(registry.camera(c), wsss, "02L")) for c in CAMERAS]
    model = PositionModel(network, shapes)
    model.target_scaler.set([-9000.0, 0.0], [5000.0, 5000.0])
    boxes, visible, runway_m, _ = flown
    for slot, camera_id in enumerate(CAMERAS):
        pose = model.cameras[slot].pose
        span = fit_effective_span_m(pose, boxes[visible[:, slot], slot], runway_m[visible[:, slot]])
        model.calibration[camera_id].geometry.set_fit(span, (0.5, 0.5, 0.03), np.array([-9000.0, 0.0, 400.0]), 5000.0)
    return model.eval()


@pytest.mark.parametrize("anchor, scale", [("geometric", "along_ray"), ("relative", "along_ray"), ("relative", "fused")])
def test_anchored_model_starts_at_the_geometric_fusion_and_exports_with_parity(registry, wsss, flown, anchor, scale):
    model = _anchored_model(registry, wsss, flown, seed=1, anchor=anchor, correction_scale=scale)
    boxes, visible, runway_m, _ = flown
    rows = visible.all(axis=1)
    with torch.no_grad():
        torch.nn.init.zeros_(model.estimator.head.weight)
        torch.nn.init.zeros_(model.estimator.head.bias)
        b = torch.tensor(boxes[rows], dtype=torch.float32)
        used = torch.ones(int(rows.sum()), 2, dtype=torch.bool)
        estimate = model.estimate_m(b, used).numpy()
        fused = fuse_views(model.features(b, used)[..., -GEOMETRIC_DIMS:], used).double().numpy()
    # a zero correction leaves exactly the fused geometric point (in metres through the target scaler)
    assert np.allclose(estimate, fused[:, :2] * 5000.0 + np.array([-9000.0, 0.0]), atol=0.05)
    model = _anchored_model(registry, wsss, flown, seed=2, anchor=anchor, correction_scale=scale)
    exported = export_model(model)
    output = OutputSpec(names=("along_m", "cross_m"), mean_m=(-9000.0, 0.0), std_m=(5000.0, 5000.0))
    positioner = OnnxPositioner(model.camera_ids, exported.calibration, exported.estimator, output)
    masks = np.array([m for m in itertools.product([False, True], repeat=2) if any(m)], bool)
    mask = masks[np.arange(int(rows.sum())) % len(masks)]
    gap = parity(model, positioner, boxes[rows].astype(np.float32), mask)
    assert gap.ok, gap
    assert gap.estimate <= PARITY_ATOL


def test_paper_model_has_no_geometry(registry, wsss):
    model = PositionModel(NetworkConfig(calibration_hidden=(8,), feature_dim=8, lstm_hidden=8, anchor="none"),
                          [CameraShape("wsss-cam1", 1920, 1080)])
    assert model.calibration["wsss-cam1"].geometry is None
    assert not any(name.endswith("pose_correction") for name, _ in model.named_parameters())


def test_train_command_default_anchor_is_the_network_default():
    from towerkit.cli.train import DEFAULT_ANCHOR

    assert DEFAULT_ANCHOR.value == NetworkConfig().anchor


def _two_view_features(model: PositionModel, flown) -> tuple[torch.Tensor, torch.Tensor]:
    """The features of the flown approach's frames both cameras saw, and their all-true used mask."""
    boxes, visible, _, _ = flown
    rows = visible.all(axis=1)
    used = torch.ones(int(rows.sum()), 2, dtype=torch.bool)
    return model.features(torch.tensor(boxes[rows], dtype=torch.float32), used), used


def test_relative_correction_cannot_see_where_the_aircraft_is(registry, wsss, flown):
    """Move every view's geometry by the same offset (an aircraft 30 m higher seen consistently by both cameras):
    the "relative" model's correction is unchanged, so its estimate moves by exactly that offset; the "geometric"
    model's correction reads absolute features and changes."""
    shift = torch.tensor([0.0, 0.0, 30.0 / 5000.0])
    for anchor, invariant in (("relative", True), ("geometric", False)):
        model = _anchored_model(registry, wsss, flown, seed=3, anchor=anchor)
        with torch.no_grad():
            features, used = _two_view_features(model, flown)
            moved = features.clone()
            moved[..., -GEOMETRIC_DIMS:-GEOMETRIC_DIMS + 3] += shift
            base = model.estimator(features, used) - fuse_views(features[..., -GEOMETRIC_DIMS:], used)[:, :2]
            other = model.estimator(moved, used) - fuse_views(moved[..., -GEOMETRIC_DIMS:], used)[:, :2]
        gap = float((base - other).abs().max())
        assert (gap < 1e-5) == invariant, (anchor, gap)


def test_reads_learned_features_says_whether_the_learned_part_moves_the_estimate(registry, wsss, flown):
    """Add-camera skips its alignment stage when `reads_learned_features` is false (issue 15): the claim must be
    the estimator's behaviour. Replace every view's learned features with noise: only the estimators that say they
    read them change their estimate."""
    for anchor in ("relative", "geometric", "none"):
        if anchor == "none":
            model = PositionModel(NetworkConfig(calibration_hidden=(8,), feature_dim=8, lstm_hidden=8, anchor="none"),
                                  [CameraShape("wsss-cam1", 1920, 1080), CameraShape("wsss-cam2", 1920, 1080)])
        else:
            model = _anchored_model(registry, wsss, flown, seed=3, anchor=anchor)
        with torch.no_grad():
            features, used = _two_view_features(model, flown)
            noisy = features.clone()
            learned = model.config.feature_dim
            noisy[..., :learned] = torch.randn(noisy[..., :learned].shape, generator=torch.Generator().manual_seed(1))
            gap = float((model.estimator(features, used) - model.estimator(noisy, used)).abs().max())
        assert (gap > 1e-4) == model.estimator.reads_learned_features, (anchor, gap)
