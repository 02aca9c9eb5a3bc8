"""The evaluation protocol on one test set: every method, the bound and the robustness conditions -> one report.

Learned models enter as `towerkit.positioning.Positioner`s (boxes, detected -> runway metres), so this package never
imports torch; towerkit.workflows.evaluate_runs loads `towerkit.train.TorchPositioner`s, and a bundle's `OnnxPositioner` would do as
well. Everything else (geometric and monocular baselines, the Cramer-Rao bound, the perturbations) is computed here
from the camera descriptors. Every method is scored on its runway metres (`score`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from towerkit.descriptors import Airport, Camera
from towerkit.evaluate.baselines import LeastSquaresConfig, ProfilePrior, assumed_attitude, least_squares_position
from towerkit.evaluate.box_ekf import BOX_EKF, box_ekf_result
from towerkit.evaluate.bound import BoundBin, FrameBound, cramer_rao_bound, summarise_bound
from towerkit.evaluate.accuracy import MethodMetrics, MethodResult, score
from towerkit.evaluate.posterior_bound import motion_psd_from_trajectories, posterior_bound_bins
from towerkit.camera.box_projection import Attitude, BoxProjector
from towerkit.evaluate.result import ConditionResult, EvaluationReport, acceptance_checks, paper_checks
from towerkit.evaluate.robustness import PATTERNS, miscalibrated, miscalibration_offsets, redraw_detections
from towerkit.evaluate.samples import EvalSet
from towerkit.evaluate.tracking import TRACKED, is_temporal, smoothed_name, tracked_result
from towerkit.errors import ModelMismatchError
from towerkit.geo import RunwayFrame
from towerkit.positioning import Positioner, RunwayPositions
from towerkit.sim.flight.aircraft import AircraftType
from towerkit.detect.noise import NoiseConfig
from towerkit.track import TrackerConfig
from towerkit.track.box_ekf import BoxEkfConfig
from towerkit.track.config import WHITE_FRACTION

GEOMETRIC = "geometric multi-view"
GEOMETRIC_PRIOR = "geometric + profile prior"


Progress = Callable[[str, int, int], None]


class SuiteOptions(BaseModel):
    """What to run besides the learned models."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    baselines: bool = True
    bound: bool = True
    camera_missing: bool = True
    miscalibration_deg: tuple[Annotated[float, Field(gt=0.0, le=10.0)], ...] = (0.2, 0.5)
    miscalibration_patterns: tuple[str, ...] = PATTERNS
    noise_factor: Annotated[float, Field(gt=0.0)] | None = 2.0
    #: Stream of the re-drawn detections (robustness run (c)): independent of the stored ones.
    noise_extra_seed: int = 1
    least_squares: LeastSquaresConfig = LeastSquaresConfig()
    #: One-sigma (m) of the profile prior of the `geometric + profile prior` baseline (None: skip that baseline).
    #: The simulated approaches stay within ~1 m RMS of the nominal profile inside 8 NM (wander); only the first
    #: ~2 km, where the random start altitude (+-60 m) is being captured, violate a 3 m prior.
    profile_prior_sigma_m: Annotated[float, Field(gt=0.0)] | None = 3.0
    #: Also score the reference model through the causal track filter (method "learned + track filter"); it runs
    #: when `tracker.measurement` is set (towerkit.workflows.evaluate_runs fills it from the model's validation metrics).
    track: bool = True
    tracker: TrackerConfig = TrackerConfig()
    #: Also score the fixed-lag smoother over that filter with this delay (s; None: no smoother row). Not a live
    #: method: replay and analysis (`towerkit run --smooth-s`). 3 s chosen on the development seed (1 s: 1.6 / 2.6 /
    #: 5.7 / 9.4 / 37.1 m, 3 s: 1.4 / 2.0 / 5.0 / 7.4 / 35.3 m against the filter's 2.0 / 3.3 / 6.5 / 10.8 / 38.9 m).
    smooth_lag_s: Annotated[float, Field(gt=0.0, le=60.0)] | None = 3.0
    #: Also score the box EKF (towerkit.track.box_ekf: coordinated turn, the boxes through the camera model, seeded
    #: by the reference model); None: no such row. Its seed sigma is the tracker's table at the full RMS.
    box_ekf: BoxEkfConfig | None = BoxEkfConfig()

    def tracks(self) -> bool:
        return self.track and self.tracker.measurement is not None


@dataclass(frozen=True)
class Geometry:
    """What the classical methods and the bound know: the runway frame, camera descriptors (in the EvalSet's slot
    order), the aircraft type and the detector noise model."""

    airport: Airport
    frame: RunwayFrame
    cameras: tuple[Camera, ...]
    aircraft: AircraftType
    noise: NoiseConfig
    #: Nominal height above the threshold as a function of along (m -> m): the prior of the on-profile bound.
    profile_up_m: Callable[[np.ndarray], np.ndarray] | None = None

    def profile_slope(self, along_m: np.ndarray) -> np.ndarray | None:
        """d up / d along of the nominal profile at each along position (central difference over 1 m)."""
        if self.profile_up_m is None:
            return None
        along = np.asarray(along_m, np.float64)
        return (self.profile_up_m(along + 0.5) - self.profile_up_m(along - 0.5)) / 1.0

    def projector(self, cameras: Sequence[Camera] | None = None) -> BoxProjector:
        from towerkit.camera import CameraModel

        models = [CameraModel.from_descriptor(c, self.airport) for c in (cameras or self.cameras)]
        return BoxProjector.build(self.frame, models, self.aircraft.box_points_body())

    @property
    def assumed_pitch_deg(self) -> float:
        return self.aircraft.angle_of_attack_deg - self.frame.runway.ils.glide_slope_deg

    def image_sizes_px(self) -> dict[str, tuple[int, int]]:
        return {c.id: (c.intrinsics.width_px, c.intrinsics.height_px) for c in self.cameras}


@dataclass(frozen=True)
class SuiteOutput:
    """The report plus what the figures need: nominal per-frame results and the per-frame bound."""

    report: EvaluationReport
    samples: EvalSet
    nominal: dict[str, MethodResult]
    frame_bound: FrameBound | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def geometric_result(
    name: str, geometry: Geometry, samples: EvalSet, config: LeastSquaresConfig,
    cameras: Sequence[Camera] | None = None, slots: Sequence[int] | None = None, description: str = "",
    prior_sigma_m: float | None = None,
) -> MethodResult:
    """Least-squares position from the boxes (all detecting cameras, or `slots`), scored on `samples`; with
    `prior_sigma_m` (and a geometry that knows its profile) the profile prior is added."""
    projector = geometry.projector(cameras)
    pitch = config.assumed_pitch_deg if config.assumed_pitch_deg is not None else geometry.assumed_pitch_deg
    attitude = assumed_attitude(len(samples), geometry.frame.runway.course_deg, pitch)
    prior = None
    if prior_sigma_m is not None and geometry.profile_up_m is not None:
        prior = ProfilePrior(geometry.profile_up_m, prior_sigma_m)
    estimate = least_squares_position(
        projector, samples.boxes_px, samples.detected, geometry.noise, attitude, config, slots=slots, prior=prior
    )
    return score(name, geometry.frame, samples, estimate.runway_m, description)


def predict_eval_set(positioner: Positioner, samples: EvalSet,
                     size_scale: tuple[float, float] | None = None) -> RunwayPositions:
    """The positioner's estimates for the frames of `samples`: its camera slots are taken from the set's (its cameras
    may be a subset; the others are ignored), and frames none of its cameras detected get NaN rows."""
    slots = [samples.camera_ids.index(c) if c in samples.camera_ids else -1 for c in positioner.camera_ids]
    missing = [c for c, s in zip(positioner.camera_ids, slots) if s < 0]
    if missing:
        raise ModelMismatchError(f"model cameras {missing} are not in the dataset (it has {list(samples.camera_ids)})")
    boxes = np.nan_to_num(np.asarray(samples.boxes_px, np.float32)[:, slots], nan=0.0)
    return positioner.predict_batch(boxes, np.asarray(samples.detected, bool)[:, slots], size_scale=size_scale)


def learned_result(name: str, positioner: Positioner, geometry: Geometry, samples: EvalSet, description: str = "",
                   size_scale: tuple[float, float] | None = None) -> MethodResult:
    """`size_scale`: the type input (Positioner.size_scale), None without it."""
    positions = predict_eval_set(positioner, samples, size_scale).runway_m
    return score(name, geometry.frame, samples, positions, description)


def frame_bound(geometry: Geometry, samples: EvalSet) -> FrameBound:
    """The per-frame Cramer-Rao bound at the true positions and attitudes with each frame's detecting cameras."""
    attitude = Attitude(samples.heading_deg, samples.pitch_deg, samples.bank_deg)
    return cramer_rao_bound(
        geometry.projector(), samples.runway_m, attitude, samples.true_boxes_px, samples.detected, geometry.noise,
        geometry.profile_slope(samples.runway_m[:, 0]),
    )


POSTERIOR_BOUND = "posterior Cramer-Rao bound"


def posterior_bounds(bound: FrameBound, samples: EvalSet, tracker: TrackerConfig
                     ) -> tuple[dict[str, tuple[BoundBin, ...]], dict[str, tuple[float, float, float]]]:
    """The bound over time for the test approaches' own motion and for the track filter's motion model."""
    assert samples.t_s is not None
    psds = {"trajectories": motion_psd_from_trajectories(samples.t_s, samples.runway_m, samples.scenario_id),
            "track filter": tuple(float(q) for q in tracker.process_psd)}
    tables = {name: posterior_bound_bins(bound, samples.t_s, samples.scenario_id, samples.dtt_nm, psd,
                                         tracker.initial_velocity_sigma_mps) for name, psd in psds.items()}
    return tables, psds  # type: ignore[return-value]


def bound_tables(bound: FrameBound, samples: EvalSet) -> dict[str, tuple[BoundBin, ...]]:
    """Bound per distance bin over all frames and per number of detecting cameras."""
    tables = {"all frames": summarise_bound(bound, samples.dtt_nm)}
    counts = samples.n_cameras
    for k in sorted(set(counts.tolist())):
        rows = counts == k
        label = f"{k} camera{'s' if k != 1 else ''}"
        tables[label] = summarise_bound(bound.take(rows), samples.dtt_nm[rows])
    return tables


def _steps(options: SuiteOptions, positioners: Mapping[str, Positioner], samples: EvalSet, with_prior: bool,
           tracked: bool = False) -> list[str]:
    steps = [f"learned: {name}" for name in positioners] + ([TRACKED] if tracked else [])
    if tracked and options.smooth_lag_s is not None:
        steps.append(smoothed_name(options.smooth_lag_s))
    if tracked and options.box_ekf is not None:
        steps.append(BOX_EKF)
    if options.baselines:
        steps += [GEOMETRIC] + [f"monocular {c}" for c in samples.camera_ids]
        if with_prior:
            steps.append(GEOMETRIC_PRIOR)
    if options.bound:
        steps.append("Cramer-Rao bound")
        if tracked:
            steps.append(POSTERIOR_BOUND)
    if options.camera_missing and len(samples.camera_ids) > 1:
        steps += [f"without {c}" for c in samples.camera_ids]
    steps += [f"miscalibration {d:g} deg {p}" for d in options.miscalibration_deg for p in options.miscalibration_patterns]
    if options.noise_factor is not None:
        steps.append(f"noise x{options.noise_factor:g}")
    return steps


def run_suite(
    geometry: Geometry,
    samples: EvalSet,
    positioners: Mapping[str, Positioner],
    options: SuiteOptions = SuiteOptions(),
    reference: str | None = None,
    scenario_seeds: Mapping[str, int] | None = None,
    dataset_info: Mapping[str, Any] | None = None,
    model_info: Mapping[str, Any] | None = None,
    progress: Progress | None = None,
) -> SuiteOutput:
    """Score every method on `samples` (frames with >= 1 detection), then the bound and the robustness runs.

    `positioners` are the learned methods by name; `reference` names the one the paper comparison and the robustness
    runs use (default: the first one).
    """
    if [c.id for c in geometry.cameras] != list(samples.camera_ids):
        raise ValueError(f"geometry cameras {[c.id for c in geometry.cameras]} != sample slots {samples.camera_ids}")
    samples = samples.with_any_detection()
    reference = reference or next(iter(positioners), None)
    with_prior = options.profile_prior_sigma_m is not None and geometry.profile_up_m is not None
    track = options.tracks() and reference in positioners and samples.t_s is not None
    steps = _steps(options, positioners, samples, with_prior, track)
    timings: dict[str, float] = {}
    done = 0

    def step(name: str) -> None:
        nonlocal done
        if progress is not None:
            progress(name, done, len(steps))
        done += 1

    def timed(name: str, work: Callable[[], Any]) -> Any:
        step(name)
        started = time.perf_counter()
        out = work()
        timings[name] = round(time.perf_counter() - started, 3)
        return out

    nominal: dict[str, MethodResult] = {}
    for name, positioner in positioners.items():
        nominal[name] = timed(f"learned: {name}", lambda p=positioner, n=name: learned_result(n, p, geometry, samples))
    extra: dict[str, Any] = {}
    if track and reference is not None:
        nominal[TRACKED], extra["track_status"] = timed(
            TRACKED, lambda: tracked_result(geometry.frame, samples, nominal[reference], options.tracker))
        lag = options.smooth_lag_s
        if lag is not None:
            smoothed = smoothed_name(lag)
            nominal[smoothed] = timed(smoothed, lambda: tracked_result(
                geometry.frame, samples, nominal[reference], options.tracker, smoothed, lag)[0])
        ekf, table = options.box_ekf, options.tracker.measurement
        if ekf is not None and table is not None and geometry.profile_up_m is not None:
            seed_noise = table.scaled(1.0 / WHITE_FRACTION, f"{table.source} / {WHITE_FRACTION:g} (full RMS)")
            nominal[BOX_EKF], extra["box_ekf_status"] = timed(BOX_EKF, lambda: box_ekf_result(
                geometry, samples, nominal[reference], seed_noise, ekf))
    ls = options.least_squares
    if options.baselines:
        nominal[GEOMETRIC] = timed(GEOMETRIC, lambda: geometric_result(
            GEOMETRIC, geometry, samples, ls, description="least squares on box centres and widths, all detecting cameras"))
        for slot, camera_id in enumerate(samples.camera_ids):
            name = f"monocular {camera_id}"
            nominal[name] = timed(name, lambda s=slot, n=name: geometric_result(
                n, geometry, samples, ls, slots=[s], description="bearing + wingspan ranging, this camera alone"))
        sigma = options.profile_prior_sigma_m
        if with_prior and sigma is not None:
            nominal[GEOMETRIC_PRIOR] = timed(GEOMETRIC_PRIOR, lambda: geometric_result(
                GEOMETRIC_PRIOR, geometry, samples, ls, prior_sigma_m=sigma,
                description=f"multi-view least squares + up = profile(along) +- {sigma:g} m"))
    bound = bounds = None
    posterior: dict[str, tuple[BoundBin, ...]] = {}
    psds: dict[str, tuple[float, float, float]] = {}
    if options.bound:
        bound = timed("Cramer-Rao bound", lambda: frame_bound(geometry, samples))
        bounds = bound_tables(bound, samples)
        if track and samples.t_s is not None:
            posterior, psds = timed(POSTERIOR_BOUND, lambda: posterior_bounds(bound, samples, options.tracker))
    extra["conditions"] = {}
    conditions = _robustness(geometry, samples, positioners, reference, options, scenario_seeds, timed,
                             extra["conditions"])
    best_count = f"{len(samples.camera_ids)} camera{'s' if len(samples.camera_ids) != 1 else ''}"
    verdict_bound = () if bounds is None else bounds.get(best_count, bounds["all frames"])
    ref_metrics = nominal[reference].metrics if reference in nominal else None
    comparison = paper_checks(ref_metrics, verdict_bound)
    tracked_metrics = nominal[TRACKED].metrics if TRACKED in nominal else None
    tracked_comparison = paper_checks(tracked_metrics, verdict_bound) if tracked_metrics is not None else ()
    baselines = tuple(r.metrics for name, r in nominal.items() if name not in positioners and not is_temporal(name))
    report = EvaluationReport(
        dataset=dict(dataset_info or {}),
        model=dict(model_info or {}),
        noise=geometry.noise.model_dump(mode="json"),
        reference_method=reference,
        nominal=tuple(r.metrics for r in nominal.values()),
        bound=() if bounds is None else bounds["all frames"],
        bound_by_camera_count={} if bounds is None else {k: v for k, v in bounds.items() if k != "all frames"},
        posterior_bound=posterior,
        posterior_bound_psd=psds,
        robustness=tuple(conditions),
        paper_checks=comparison,
        tracked_method=TRACKED if tracked_metrics is not None else None,
        tracked_paper_checks=tracked_comparison,
        checks=acceptance_checks(ref_metrics, baselines, tuple(conditions), comparison, tracked=tracked_comparison),
        timings_s=timings,
    )
    if progress is not None:
        progress("done", len(steps), len(steps))
    return SuiteOutput(report, samples, nominal, bound, extra)


def _robustness(
    geometry: Geometry,
    samples: EvalSet,
    positioners: Mapping[str, Positioner],
    reference: str | None,
    options: SuiteOptions,
    scenario_seeds: Mapping[str, int] | None,
    timed: Callable[[str, Callable[[], Any]], Any],
    kept: dict[tuple[str, str], tuple[MethodResult, EvalSet]],
) -> list[ConditionResult]:
    """The robustness conditions; every method's per-frame result under each is kept in `kept` (for the
    approach-bootstrap intervals)."""
    ls = options.least_squares
    learned = positioners.get(reference) if reference else None
    out: list[ConditionResult] = []

    def methods(subset: EvalSet, label: str, cameras: Sequence[Camera] | None = None) -> tuple[MethodMetrics, ...]:
        rows = []
        if learned is not None and reference is not None:
            rows.append(learned_result(reference, learned, geometry, subset, label))
        rows.append(geometric_result(GEOMETRIC, geometry, subset, ls, cameras=cameras, description=label))
        kept.update({(label, r.method): (r, subset) for r in rows})
        return tuple(r.metrics for r in rows)

    if options.camera_missing and len(samples.camera_ids) > 1:
        for camera_id in samples.camera_ids:
            subset = samples.without_cameras([camera_id]).with_any_detection()
            label = f"without {camera_id}"
            out.append(timed(label, lambda s=subset, lb=label: ConditionResult(
                condition=lb, kind="camera_missing", methods=methods(s, lb),
                note=f"{camera_id} out of service at test time: frames the other cameras detected")))
    for offset in options.miscalibration_deg:
        for pattern in options.miscalibration_patterns:
            offsets = miscalibration_offsets(samples.camera_ids, offset, pattern)
            wrong = [miscalibrated(c, *offsets[c.id]) for c in geometry.cameras]
            label = f"miscalibration {offset:g} deg {pattern}"
            note = ", ".join(f"{cid}: az {a:+g}, el {e:+g} deg" for cid, (a, e) in offsets.items())

            def run(wrong: list[Camera] = wrong, label: str = label, note: str = note) -> ConditionResult:
                # Only the geometric baseline here: the learned model reads no descriptor at test time, its
                # descriptors entered through its training data. The learned row under this condition needs a model
                # trained on data simulated from the wrong descriptors (towerkit.workflows.robustness).
                result = geometric_result(GEOMETRIC, geometry, samples, ls, cameras=wrong, description=label)
                kept[(label, GEOMETRIC)] = (result, samples)
                return ConditionResult(condition=label, kind="miscalibration", methods=(result.metrics,),
                                       note=f"descriptor errors ({note}); observations from the true pose; geometric "
                                            "baseline only (no model trained on the wrong descriptors)")
            out.append(timed(label, run))
    if options.noise_factor is not None:
        factor = options.noise_factor
        label = f"noise x{factor:g}"
        if scenario_seeds is None:
            raise ValueError("the noise robustness run needs the scenarios' seeds (scenarios.csv seed column)")

        def noisy() -> ConditionResult:
            redrawn = redraw_detections(
                samples, geometry.noise.scaled(factor), geometry.image_sizes_px(), scenario_seeds, options.noise_extra_seed
            ).with_any_detection()
            return ConditionResult(condition=label, kind="noise", methods=methods(redrawn, label),
                                   note=f"detections re-drawn with NoiseConfig.scaled({factor:g}); the bound scales by {factor:g}")
        out.append(timed(label, noisy))
    return out
