"""Fleet mixes: which aircraft types fly a dataset's approaches (issue 17 item 4).

A tower sees narrow-bodies, wide-bodies and regional jets, and a box reads range mostly through the aircraft's
size: an A330's 60 m span seen as a B737's 36 m reads at about 0.6x its range. A `FleetMix` draws each scenario's
type from weights; the draw has its own random stream (spawn key 2 of the scenario seed), so the trajectory and
detector-noise draws of a scenario do not depend on whether a fleet is drawn (docs/DATASET.md "Fleet mixes").

`DEFAULT_FLEET` is an ASSUMED hub mix (no traffic statistics ship with towerkit): half narrow-body (A320, B738),
four tenths wide-body (A359, B789, A333), one tenth regional (E190). Dimensions and approach speeds come from
OpenAP through `towerkit.sim.flight.aircraft`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from towerkit.sim.flight.aircraft import aircraft_type, known_aircraft_codes

#: Spawn key of the fleet stream (0: trajectory, 1: detector noise; towerkit.sim.flight.scenarios).
FLEET_STREAM = 2

#: Each type's class, for the per-type tables.
TYPE_CLASSES: dict[str, str] = {
    "A320": "narrow-body", "A321": "narrow-body", "B738": "narrow-body",
    "A333": "wide-body", "A359": "wide-body", "B789": "wide-body", "B77W": "wide-body", "B744": "wide-body",
    "A388": "wide-body", "E190": "regional",
}


class FleetMix(BaseModel):
    """Type code -> relative weight (any positive numbers; normalised when drawing)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    types: dict[str, Annotated[float, Field(gt=0.0, allow_inf_nan=False)]]

    @field_validator("types")
    @classmethod
    def _known(cls, value: dict[str, float]) -> dict[str, float]:
        if not value:
            raise ValueError("a fleet mix needs at least one aircraft type")
        codes = [str(code).strip().upper() for code in value]
        unknown = sorted(set(codes) - set(known_aircraft_codes()))
        if unknown:
            raise ValueError(f"unknown aircraft types {unknown} (known: {', '.join(known_aircraft_codes())})")
        if len(set(codes)) != len(codes):
            raise ValueError(f"aircraft types repeat: {sorted(value)}")
        return {code: float(w) for code, w in sorted(zip(codes, value.values()))}

    @property
    def codes(self) -> tuple[str, ...]:
        return tuple(self.types)

    def probabilities(self) -> np.ndarray:
        weights = np.array(list(self.types.values()), dtype=np.float64)
        return weights / weights.sum()

    def draw(self, scenario_seed: int) -> str:
        """The type of the scenario with this seed (its own stream: the other draws are unchanged)."""
        rng = np.random.default_rng(np.random.SeedSequence(int(scenario_seed), spawn_key=(FLEET_STREAM,)))
        return self.codes[int(rng.choice(len(self.codes), p=self.probabilities()))]

    def label(self) -> str:
        """'A320 25%, B738 25%, ...' for reports."""
        return ", ".join(f"{c} {100.0 * p:.0f}%" for c, p in zip(self.codes, self.probabilities()))


DEFAULT_FLEET = FleetMix(types={"A320": 0.25, "B738": 0.25, "A359": 0.15, "B789": 0.15, "A333": 0.10, "E190": 0.10})


def parse_fleet(text: str) -> FleetMix:
    """'default' or 'A320=0.4,B738=0.3,A359=0.3' -> FleetMix (ValueError naming the rule)."""
    text = text.strip()
    if text.lower() == "default":
        return DEFAULT_FLEET
    weights: dict[str, float] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        code, sep, weight = part.partition("=")
        try:
            value = float(weight) if sep else math.nan
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ValueError(f"fleet entry {part!r} must be TYPE=WEIGHT with a number (e.g. A320=0.4)")
        weights[code] = value
    try:
        return FleetMix(types=weights)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise ValueError(str(first["msg"]).removeprefix("Value error, ")) from None


def size_ratios(trained_on: str, flown: str) -> tuple[float, float]:
    """(span, overall height) of the type a model was trained on over those of the type flown: the width and height
    factors that make the flown type's boxes the size the trained type's would be at the same place (the type
    input, towerkit.positioning). Both, not one: a wide-body is relatively lower than a narrow-body (A359
    17.05 / 64.75 m against B738 12.55 / 34.32 m), and the box aspect tells the estimator the attitude."""
    a, b = aircraft_type(trained_on), aircraft_type(flown)
    return a.span_m / b.span_m, a.height_m / b.height_m


def fleet_size_spread(counts: Mapping[str, int]) -> float:
    """Standard deviation of log(span) over the types flown (type -> number of approaches): the relative spread of
    range-from-width when the type is unknown (0 for one type). For the default mix about 0.29."""
    codes = [c for c, n in counts.items() if n > 0]
    if len(codes) < 2:
        return 0.0
    weights = np.array([counts[c] for c in codes], dtype=np.float64)
    logs = np.log([aircraft_type(c).span_m for c in codes])
    mean = float(np.average(logs, weights=weights))
    return float(np.sqrt(np.average((logs - mean) ** 2, weights=weights)))


def known_sizes_m() -> dict[str, tuple[float, float]]:
    """Type code -> (wing span, overall height) in m of every known type: the table a bundle carries for the type
    input (a tower install has no OpenAP)."""
    return {code: (aircraft_type(code).span_m, aircraft_type(code).height_m) for code in known_aircraft_codes()}


__all__ = ["DEFAULT_FLEET", "FLEET_STREAM", "TYPE_CLASSES", "FleetMix", "fleet_size_spread", "known_sizes_m", "parse_fleet", "size_ratios"]
