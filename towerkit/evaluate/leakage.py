"""Refuse to score a run on scenarios it was trained or validated on (issue 11, docs/CONVENTIONS.md section 6: split by
scenario, never by frame).

A dataset made with another scenario count or master seed can hold, under the same or another id, a scenario the run
trained on: `scenario_grid` derives each scenario's seed from (master seed, index) alone, so a 30-scenario seed-0
dataset's test scenarios s12 and s21 are train scenarios of the 25-scenario seed-0 run. Such a scenario has the same
trajectory and the same detector noise, so its error is a training error.

What a run saw is read from its config.json `dataset` block: `fit_scenarios` (seed and start parameters of every
train and validation scenario, written by `towerkit.train` since issue 11) or, for older runs, the scenario ids of
`split.train` / `split.val` and the dataset's master `seed`, from which `scenario_seed` gives each one's seed.

A start match needs equal START_PARAMETERS and, where both sides recorded them (runs and datasets since approaches
are flown with FTE and wind), equal APPROACH_PARAMETERS: two controlled datasets (fixed speed, no FTE) can share a
start point without sharing a trajectory.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from towerkit.errors import DataError
from towerkit.sim.flight.scenarios import APPROACH_PARAMETERS, START_PARAMETERS, scenario_seed

#: scenarios.csv stores them with 4 decimals; equal to that precision = the same start.
_DECIMALS = 4
_GRID_ID = re.compile(r"^s(\d+)$")


@dataclass(frozen=True)
class SeenScenario:
    """One scenario a run trained or validated on: its role, seed and (when recorded) start parameters."""

    scenario_id: str
    role: str
    seed: int | None
    start: tuple[float, ...] | None
    draws: tuple[object, ...] | None = None


def _start(row: Mapping[str, Any]) -> tuple[float, ...] | None:
    try:
        return tuple(round(float(row[name]), _DECIMALS) for name in START_PARAMETERS)
    except (KeyError, TypeError, ValueError):
        return None


def _draws(row: Mapping[str, Any]) -> tuple[object, ...] | None:
    try:
        return tuple(
            str(row[name]) if name == "family" else round(float(row[name]), _DECIMALS) for name in APPROACH_PARAMETERS
        )
    except (KeyError, TypeError, ValueError):
        return None


def _same_approach(seen: SeenScenario, row: Mapping[str, Any]) -> bool:
    draws = _draws(row)
    return seen.draws is None or draws is None or seen.draws == draws


def seen_scenarios(run_dataset: Mapping[str, Any]) -> list[SeenScenario]:
    """The train and validation scenarios of a run (its config.json `dataset` block; see the module docstring)."""
    recorded = run_dataset.get("fit_scenarios")
    if isinstance(recorded, list) and recorded:
        return [
            SeenScenario(str(r.get("scenario_id")), str(r.get("role")),
                         None if r.get("seed") is None else int(r["seed"]), _start(r), _draws(r))
            for r in recorded if isinstance(r, Mapping)
        ]
    split = run_dataset.get("split") or {}
    master = run_dataset.get("seed")
    out = []
    for role in ("train", "val"):
        for scenario_id in split.get(role, []) if isinstance(split, Mapping) else []:
            match = _GRID_ID.match(str(scenario_id))
            seed = scenario_seed(int(master), int(match.group(1))) if match and master is not None else None
            out.append(SeenScenario(str(scenario_id), role, seed, None))
    return out


def refuse_seen_test_scenarios(
    run_dir: Path | str, run_dataset: Mapping[str, Any], scenarios: pd.DataFrame, data_dir: Path | str
) -> None:
    """Raise DataError (one line, the first offending scenario named) when a `split == test` scenario of
    `scenarios` (a dataset's scenarios.csv) has the seed or the start parameters of a scenario the run at `run_dir`
    trained or validated on."""
    seen = seen_scenarios(run_dataset)
    by_seed = {s.seed: s for s in seen if s.seed is not None}
    by_start: dict[tuple[float, ...], list[SeenScenario]] = {}
    for s in seen:
        if s.start is not None:
            by_start.setdefault(s.start, []).append(s)
    test = scenarios[scenarios["split"].astype(str) == "test"]
    for _, row in test.sort_values("scenario_id").iterrows():
        seed = int(row["seed"]) if "seed" in row and pd.notna(row["seed"]) else None
        hit, what = by_seed.get(seed), "seed"
        if hit is None:
            same = [s for s in by_start.get(_start(row), []) if _same_approach(s, row)]  # type: ignore[arg-type]
            hit, what = (same[0] if same else None), "start (" + ", ".join(START_PARAMETERS) + ")"
        if hit is not None:
            role = "training" if hit.role == "train" else "validation"
            raise DataError(
                f"{Path(data_dir) / 'scenarios.csv'}: test scenario {row['scenario_id']} has the {what} of {role} "
                f"scenario {hit.scenario_id} of the run {run_dir} (config.json dataset.split): scoring it would "
                "report a training error; evaluate on a dataset simulated with another --seed, or on the run's own"
            )
