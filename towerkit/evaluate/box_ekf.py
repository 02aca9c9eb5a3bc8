"""The "box EKF" method: the coordinated-turn EKF on the boxes (towerkit.track.box_ekf), seeded by the reference
model's per-frame positions, one test approach at a time in time order, scored on the same frames."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from towerkit.camera.box_projection import BoxProjector
from towerkit.evaluate.accuracy import MethodResult, score
from towerkit.evaluate.samples import EvalSet
from towerkit.geo import METRES_PER_NM
from towerkit.track import MeasurementNoise
from towerkit.track.box_ekf import BoxEkf, BoxEkfConfig, HullBank

if TYPE_CHECKING:
    from towerkit.evaluate.suite import Geometry
    from towerkit.sim.flight.aircraft import AircraftType

BOX_EKF = "box EKF (coordinated turn, seeded by learned)"


def with_size_state(config: BoxEkfConfig, hull_span_m: float, prior_mean_log_span: float,
                    prior_sigma: float) -> BoxEkfConfig:
    """`config` with the size state (issue 17 item 4): the hull of a type whose span is `hull_span_m`, scaled from a
    prior of mean log span `prior_mean_log_span` (log m) and one-sigma `prior_sigma` (the fleet mix's log-span
    mean and spread: towerkit.evaluate.size_bound.fleet_size_prior)."""
    return config.model_copy(update={"size_state": True, "size_prior_log": prior_mean_log_span - math.log(hull_span_m),
                                     "size_prior_sigma": prior_sigma})


def with_span_height_state(config: BoxEkfConfig, hull_span_m: float, hull_height_m: float,
                           prior: tuple[float, float, float, float, float]) -> BoxEkfConfig:
    """`config` with the "span-height" size state: `prior` = (mean log span, sigma, mean log height, sigma,
    correlation) of the fleet (towerkit.evaluate.size_bound.fleet_span_height_prior), relative to the hull's."""
    ms, ss, mh, sh, rho = prior
    return config.model_copy(update={
        "size_state": True, "size_axes": "span-height", "size_prior_log": ms - math.log(hull_span_m),
        "size_prior_sigma": ss, "size_height_prior_log": mh - math.log(hull_height_m), "size_height_prior_sigma": sh,
        "size_prior_correlation": rho})


@dataclass(frozen=True)
class HullBankSpec:
    """The members of a towerkit.track.box_ekf.HullBank: one hull (a type's shape) each, its filter configuration
    (size state and prior relative to that hull) and log prior, and the bank's pruning margin."""

    hulls: tuple["AircraftType", ...]
    configs: tuple[BoxEkfConfig, ...]
    log_priors: tuple[float, ...]
    prune_log: float | None = None


#: A bank member whose score is this far (nats) below the best is no longer stepped (HullBank.prune_log): e^-30,
#: far beyond any doubt, so pruning only saves work.
HULL_BANK_PRUNE_LOG = 30.0


def fleet_hull_bank(counts: Mapping[str, int], trained: str, config: BoxEkfConfig,
                    prior: tuple[float, float, float, float, float],
                    prune_log: float | None = HULL_BANK_PRUNE_LOG) -> HullBankSpec:
    """The no-type track's hull bank over a fleet: one member per class of the types flown (`counts`: type ->
    approaches of the training split; towerkit.sim.flight.fleet.TYPE_CLASSES, a type outside it its own class).
    Its hull is the trained type's in that type's class, else the class's most central type (nearest the class's
    approach-weighted mean log span, length and height); each member has the span-height size state with the
    fleet's joint `prior` (towerkit.evaluate.size_bound.fleet_span_height_prior) relative to its hull, and the log
    of its class's share of the approaches as log prior. The tower is not told the type: the classes' shapes and
    shares are what the training split shows it."""
    from towerkit.sim.flight.aircraft import aircraft_type
    from towerkit.sim.flight.fleet import TYPE_CLASSES

    flown = {str(c).upper(): int(n) for c, n in counts.items() if n > 0}
    if not flown:
        raise ValueError("no aircraft type flown")
    trained = trained.upper()
    classes: dict[str, list[str]] = {}
    for code in flown:
        classes.setdefault(TYPE_CLASSES.get(code, code), []).append(code)
    total = float(sum(flown.values()))
    order = sorted(classes, key=lambda k: (trained not in classes[k], k))  # the trained type's class first
    hulls, configs, log_priors = [], [], []
    for name in order:
        codes = classes[name]
        if trained in codes:
            code = trained
        else:
            logs = np.log([[aircraft_type(c).span_m, aircraft_type(c).length_m, aircraft_type(c).height_m] for c in codes])
            w = np.array([flown[c] for c in codes], np.float64)
            mean = np.average(logs, axis=0, weights=w)
            code = codes[int(np.argmin(np.sum((logs - mean) ** 2, axis=1)))]
        hull = aircraft_type(code)
        hulls.append(hull)
        configs.append(with_span_height_state(config, hull.span_m, hull.height_m, prior))
        log_priors.append(math.log(sum(flown[c] for c in codes) / total))
    return HullBankSpec(tuple(hulls), tuple(configs), tuple(log_priors), prune_log)


def hull_bank_members(bank: HullBankSpec, geometry: "Geometry", projector: BoxProjector | None = None
                      ) -> list[tuple[BoxProjector, float, BoxEkfConfig]]:
    """HullBank's members for `bank` over `geometry`'s cameras: each hull's projector (the cameras of `projector`,
    built once), the pitch it flies (`Geometry.assumed_pitch_deg` with that hull) and its filter configuration."""
    from dataclasses import replace

    cameras = (projector or geometry.projector()).cameras
    members = []
    for hull, config in zip(bank.hulls, bank.configs):
        flown = replace(geometry, aircraft=hull)
        members.append((BoxProjector.build(geometry.frame, cameras, hull.box_points_body()), flown.assumed_pitch_deg,
                        config))
    return members


def box_ekf_positions(geometry: "Geometry", samples: EvalSet, learned: MethodResult, seed_noise: MeasurementNoise,
                      config: BoxEkfConfig = BoxEkfConfig(), bank: HullBankSpec | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(S, 3) positions and (S,) statuses. The seed sigma per frame comes from `seed_noise` (the learned model's
    validation table at its full RMS: a seed must not be trusted more than the model is; its one-view table for a
    frame one camera saw, when it has one); a new track starts at
    the nominal profile's height there (the boxes' elevation fixes it within frames). With `bank` the filter is a
    HullBank of its members (`config` and the geometry's aircraft unused; each member flies its hull's pitch)."""
    if samples.t_s is None:
        raise ValueError("the box EKF needs frame times (EvalSet.t_s)")
    if geometry.profile_up_m is None:
        raise ValueError("the box EKF starts a track at the runway's nominal profile height: the geometry has none")
    projector = geometry.projector()
    members = None if bank is None else hull_bank_members(bank, geometry, projector)
    out = np.full((len(samples), 3), np.nan)
    status = np.full(len(samples), "lost", dtype=object)
    seeds = learned.pred_runway_m
    touchdown = geometry.frame.touchdown_along_m
    for scenario in dict.fromkeys(samples.scenario_id.tolist()):
        course = geometry.frame.runway.course_deg
        ekf: BoxEkf | HullBank = (BoxEkf(projector, course, geometry.assumed_pitch_deg, geometry.noise, config)
                                  if members is None else
                                  HullBank(members, course, geometry.noise, list(bank.log_priors), bank.prune_log))
        rows = np.flatnonzero(samples.scenario_id == scenario)
        rows = rows[np.argsort(samples.t_s[rows], kind="stable")]
        for row in rows:
            seed = seeds[row, :2]
            along = float(seed[0]) if np.isfinite(seed[0]) else touchdown - 5.0 * METRES_PER_NM
            views = int(np.count_nonzero(samples.detected[row]))
            sigma = seed_noise.sigma_m(abs(touchdown - along) / METRES_PER_NM, 2, views)
            up = float(geometry.profile_up_m(np.array([along]))[0])
            estimate = ekf.step(float(samples.t_s[row]), samples.boxes_px[row], samples.detected[row], seed, sigma, up)
            out[row], status[row] = estimate.position_m, estimate.status
    return out, status.astype(str)


def box_ekf_result(geometry: "Geometry", samples: EvalSet, learned: MethodResult, seed_noise: MeasurementNoise,
                   config: BoxEkfConfig = BoxEkfConfig(), name: str = BOX_EKF, bank: HullBankSpec | None = None
                   ) -> tuple[MethodResult, np.ndarray]:
    positions, status = box_ekf_positions(geometry, samples, learned, seed_noise, config, bank)
    if bank is not None:  # the members share everything but the hull and the size prior relative to it
        config = bank.configs[0]
    size = "" if not config.size_state else (
        f"; one filter per hull of the fleet's classes ({', '.join(h.code for h in bank.hulls)}; log priors "
        f"{', '.join(f'{v:.2f}' for v in bank.log_priors)}), the output the member whose boxes fit best so far, each "
        f"with the span-height size state (prior span {math.exp(config.size_prior_log) * bank.hulls[0].span_m:.1f} m, "
        f"log sigma {config.size_prior_sigma:.3f}, height {math.exp(config.size_height_prior_log) * bank.hulls[0].height_m:.1f} m, "
        f"log sigma {config.size_height_prior_sigma:.3f}, correlation {config.size_prior_correlation:.3f})"
        if bank is not None else
        f"; size estimated (log scale of the {geometry.aircraft.code} hull, prior {config.size_prior_log:+.3f} "
        f"+- {config.size_prior_sigma:.3f})" if config.size_axes == "uniform" else
        f"; size estimated (log scales of the {geometry.aircraft.code} hull's span and length, prior "
        f"{config.size_prior_log:+.3f} +- {config.size_prior_sigma:.3f}, and height, prior "
        f"{config.size_height_prior_log:+.3f} +- {config.size_height_prior_sigma:.3f}, correlation "
        f"{config.size_prior_correlation:.3f})")
    description = (f"EKF on every camera's box (centre, width, height) through the camera model and the type's shape{size}, "
                   f"coordinated-turn motion (q V {config.speed_psd:g}, omega {config.turn_psd:g}, vz "
                   f"{config.vertical_psd:g}, position {config.position_psd:g}), started and restarted at the learned "
                   "per-frame estimate")
    return score(name, geometry.frame, samples, positions, description), status

