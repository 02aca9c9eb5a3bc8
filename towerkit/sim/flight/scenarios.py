"""The scenario grid of a dataset and its seeds (docs/CONVENTIONS.md section 6).

Scenario i flies at time of day `times[i % T]`; it is start number `i // T` of that time. The split is by scenario:
in every time-of-day group, `test_per_time_of_day` scenarios (drawn with the master seed; at least one stays train)
are `test`, so the paper grid (5 times x 5 starts) gives 20 train and 5 test, one test scenario per time of day.

Seeds: each scenario gets an integer seed from `SeedSequence(master, spawn_key=(0, i))`; its trajectory and each
camera's detector noise get their own streams from that integer (`SeedSequence(seed, spawn_key=(0,))` and
`(1, crc32(camera_id))`), so a scenario is reproducible from its row in scenarios.csv alone, and adding or removing
a camera changes no other camera's noise.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

PAPER_TIMES_OF_DAY: tuple[str, ...] = ("06:00", "08:00", "12:00", "17:00", "18:00")
#: The scenarios.csv columns that, with its seed and the approach configuration, define a scenario's trajectory.
START_PARAMETERS: tuple[str, ...] = ("start_cross_m", "start_up_m", "start_speed_kt")
#: The per-approach draws recorded beside them (trajectory.ApproachParameters; absent from datasets written before
#: approaches were flown with FTE and wind, which read them as intercept, 0, 0, 0, 0).
APPROACH_PARAMETERS: tuple[str, ...] = ("family", "lateral_fte_m", "vertical_fte_m", "headwind_kt", "crosswind_kt")
_HHMM = re.compile(r"^([01][0-9]|2[0-3]):[0-5][0-9]$")


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario of the grid: id (s00, s01, ...), index, time of day (HH:MM local), split and seed."""

    scenario_id: str
    index: int
    time_of_day: str
    split: str
    seed: int


def valid_time_of_day(value: str) -> bool:
    return bool(_HHMM.match(value))


def scenario_seed(master_seed: int, index: int) -> int:
    """The integer seed of scenario `index` (63 bits, so it fits every int64 column)."""
    state = np.random.SeedSequence(int(master_seed), spawn_key=(0, int(index))).generate_state(1, dtype=np.uint64)
    return int(state[0] >> np.uint64(1))


def trajectory_rng(seed: int) -> np.random.Generator:
    """The stream a scenario's trajectory is drawn from."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0,)))


def noise_rng(seed: int, camera_id: str, extra_seed: int | None = None) -> np.random.Generator:
    """The detector-noise stream of one camera in one scenario (`extra_seed` gives an independent alternative)."""
    key = (1, zlib.crc32(camera_id.encode("utf-8")))
    entropy = int(seed) if extra_seed is None else [int(seed), int(extra_seed)]
    return np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=key))


def scenario_grid(
    n_scenarios: int, master_seed: int, times_of_day: Sequence[str] = PAPER_TIMES_OF_DAY, test_per_time_of_day: int = 1
) -> list[ScenarioSpec]:
    """The scenarios of a dataset, in id order (see the module docstring)."""
    times = tuple(times_of_day)
    width = max(2, len(str(max(n_scenarios - 1, 0))))
    split_rng = np.random.default_rng(np.random.SeedSequence(int(master_seed), spawn_key=(1,)))
    test: set[int] = set()
    for group in range(len(times)):
        members = [i for i in range(n_scenarios) if i % len(times) == group]
        count = min(test_per_time_of_day, len(members) - 1)
        if count > 0:
            test.update(int(i) for i in split_rng.choice(members, size=count, replace=False))
    return [
        ScenarioSpec(
            scenario_id=f"s{i:0{width}d}",
            index=i,
            time_of_day=times[i % len(times)],
            split="test" if i in test else "train",
            seed=scenario_seed(master_seed, i),
        )
        for i in range(n_scenarios)
    ]
