"""Evaluate on a recording (`towerkit evaluate --recorded DIR`): run directories and/or a bundle scored on real
camera boxes against ADS-B / multilateration truth, through the same suite and report directory as the simulator's
test split (towerkit.evaluate.suite, towerkit.evaluate.output).

What differs from a dataset: the truth is interpolated surveillance (towerkit.recorded.align), there are no true
boxes (no Cramer-Rao bound, no noise x2 re-draw), no scenario seeds (no leakage check: a recording is not a
simulated scenario), and the geometric baselines weight boxes with the benchmark's detector noise model
(docs/CONVENTIONS.md section 6), since a real detector's noise is not known.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from towerkit.descriptors import Airport, Camera, Registry
from towerkit.detect.noise import NoiseConfig
from towerkit.errors import DataError, ModelMismatchError
from towerkit.evaluate.bootstrap import report_intervals
from towerkit.evaluate.output import write_report_dir
from towerkit.evaluate.recorded import eval_set_of_recording
from towerkit.evaluate.suite import Geometry, Progress, SuiteOptions, SuiteOutput, run_suite
from towerkit.geo import RunwayFrame
from towerkit.recorded import AlignedRecording, Recording, align_with_truth, load_recording
from towerkit.sim.flight.aircraft import aircraft_type
from towerkit.sim.flight.profile import vertical_profile
from towerkit.sim.flight.trajectory import ApproachConfig
from towerkit.workflows.evaluate_runs import load_positioner, read_history, tracker_for_run

BUNDLE = "bundle"


def recorded_options(options: SuiteOptions) -> SuiteOptions:
    """The suite options a recording supports: no bound and no noise re-draw (both need true boxes)."""
    return options.model_copy(update={"bound": False, "noise_factor": None})


def _aircraft(recording: Recording, aligned: AlignedRecording, needed: bool) -> Any:
    """The type the baselines size the aircraft with: recording.yaml's, else the most common of the approaches."""
    code = recording.meta.aircraft_type or next(
        (c for c, _ in Counter(t for t in aligned.aircraft_types.values() if t).most_common()), None)
    if code is None:
        if needed:
            raise DataError(f"{recording.root / 'recording.yaml'}: aircraft_type is needed by the geometric baselines "
                            "(no surveillance row names one); add it or pass --no-baselines")
        code = "B738"  # only the projector of unused baselines reads it
    return aircraft_type(code)


def recorded_geometry(recording: Recording, airport: Airport, cameras: Mapping[str, Camera], aligned: AlignedRecording,
                      baselines: bool) -> Geometry:
    """Runway frame, the recording's cameras (slot order) from `cameras`, aircraft type and the benchmark's noise
    model."""
    missing = [c for c in recording.camera_ids if c not in cameras]
    if missing:
        raise DataError(f"{recording.root / 'recording.yaml'}: camera {missing[0]} has no descriptor (not in the "
                        f"descriptor tree, the run or the bundle); cameras known: {', '.join(sorted(cameras))}")
    frame = RunwayFrame.of(airport, recording.meta.runway)
    approach = ApproachConfig()
    profile = vertical_profile(frame, approach.default_intercept_nm, approach.glide_slope_transition_m)
    return Geometry(airport, frame, tuple(cameras[c] for c in recording.camera_ids),
                    _aircraft(recording, aligned, baselines), NoiseConfig(), profile.up_m)


def recording_info(recording: Recording, aligned: AlignedRecording) -> dict[str, Any]:
    meta = recording.meta
    return {
        "path": str(recording.root), "kind": "recording", "airport": meta.airport, "runway": meta.runway,
        "cameras": ", ".join(recording.camera_ids), "approaches": len(set(aligned.approach.tolist())),
        "frame-sets": aligned.n_frame_sets, "frame-sets with truth": len(aligned),
        "dropped without truth": aligned.drops.total, "altitude": meta.altitude,
        "qnh_hpa": meta.qnh_hpa if meta.qnh_hpa is not None else "not given",
    }


def evaluate_recorded(
    recording_dir: Path,
    out_dir: Path | None,
    models: Mapping[str, Path] = {},
    bundle_path: Path | None = None,
    options: SuiteOptions = SuiteOptions(),
    registry: Registry | None = None,
    progress: Progress | None = None,
    notify: Callable[[str], None] = print,
) -> SuiteOutput:
    """Score the run directories `models` (name -> RUN_DIR; the first is the reference) and/or the bundle at
    `bundle_path` (named "learned" when it is the only model, else "bundle") and the baselines on a recording;
    write the report directory when `out_dir` is given. `notify` gets the recording's warnings (missing QNH,
    frame-sets dropped for want of truth)."""
    from towerkit.bundle import open_bundle  # the bundle's OnnxPositioner; no torch

    options = recorded_options(options)
    recording = load_recording(recording_dir)
    bundle = open_bundle(bundle_path) if bundle_path is not None else None
    registry = registry or Registry.default()
    if bundle is not None and not models:
        airport, cameras = bundle.airport, {c.id: c for c in bundle.cameras}
    else:
        airport = registry.airport(recording.meta.airport)
        cameras = {**registry.cameras, **({c.id: c for c in bundle.cameras} if bundle is not None else {})}
    if airport.icao != recording.meta.airport:
        raise ModelMismatchError(f"{bundle_path}: bundle is for {airport.icao}, the recording for {recording.meta.airport}")
    frame = RunwayFrame.of(airport, recording.meta.runway)
    aligned = align_with_truth(recording, frame, notify)
    samples = eval_set_of_recording(aligned)
    geometry = recorded_geometry(recording, airport, cameras, aligned, options.baselines)
    positioners = {name: load_positioner(Path(run), geometry) for name, run in models.items()}
    notes: list[str] = [
        f"truth: {recording.root / 'surveillance.csv'} interpolated linearly in the runway frame to each frame-set "
        f"(gaps over {recording.meta.max_truth_gap_s:g} s refused); {aligned.drops.describe(recording.meta.max_truth_gap_s)}",
        "geometric baselines weight the boxes with the benchmark's detector noise model (a recorded detector's "
        "noise is not known); no Cramer-Rao bound or noise re-draw (no true boxes in a recording)",
    ]
    reference = next(iter(models), None)
    tracker_source = None if options.tracker.measurement is None else options.tracker.measurement.source
    if bundle is not None:
        if bundle.runway != recording.meta.runway:
            raise ModelMismatchError(f"{bundle_path}: bundle is for runway {bundle.runway}, the recording for "
                                     f"{recording.meta.runway}")
        name = BUNDLE if models else "learned"
        positioners[name] = bundle.positioner()
        reference = reference or name
    if reference is not None and options.track and options.tracker.measurement is None:
        if reference in models:
            tracker, source = tracker_for_run(Path(models[reference]), options.tracker)
        else:
            from towerkit.runtime.tracking import bundle_tracker_config

            tracker, warning = bundle_tracker_config(bundle, options.tracker)
            source = warning or f"track filter: measurement sigma from the bundle's manifest metrics"
        options = options.model_copy(update={"tracker": tracker})
        notes.append(source)
        tracker_source = tracker.measurement.source if tracker.measurement else None
    model_info = {} if reference is None else {
        "reference": str(models[reference]) if reference in models else str(bundle_path)}
    output = run_suite(geometry, samples, positioners, options, reference, None, recording_info(recording, aligned),
                       model_info, progress)
    report = output.report.model_copy(update={
        "title": "towerkit evaluation on a recording", "notes": tuple(notes),
        "intervals": report_intervals(output.nominal, output.samples, reference, dict(output.extra.get("conditions", {}))),
        "tracker_sigma_source": tracker_source})
    output = replace(output, report=report)
    if out_dir is not None:
        history = read_history(Path(models[reference])) if reference in models else None
        write_report_dir(out_dir, output, history)
    return output
