"""Split by scenario, never by frame (docs/CONVENTIONS.md section 6): consecutive frames at 30 fps are near-duplicates, so a
frame-level split would leak the validation set into training."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from towerkit.errors import DataError
from towerkit.sim.flight.scenarios import APPROACH_PARAMETERS, START_PARAMETERS


@dataclass(frozen=True)
class ScenarioSplit:
    """Scenario ids of each role (sorted)."""

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]


def split_scenarios(scenarios: pd.DataFrame, n_val: int, seed: int) -> ScenarioSplit:
    """Hold `n_val` of the `split == train` scenarios out for validation, one per time of day in turn (when the
    table has `time_of_day`) so validation sees every lighting/geometry group; `split == test` stays test.
    Deterministic for a given seed."""
    ids = scenarios["scenario_id"].astype(str).to_numpy()
    roles = scenarios["split"].astype(str).to_numpy()
    train_ids = sorted(ids[roles == "train"])
    test_ids = sorted(ids[roles == "test"])
    if n_val < 0 or n_val >= len(train_ids):
        raise DataError(
            f"scenarios.csv: cannot hold out {n_val} validation scenarios from {len(train_ids)} train scenarios "
            "(need at least one left to train on; lower --val-scenarios)"
        )
    rng = np.random.default_rng(seed)
    if "time_of_day" in scenarios.columns:
        groups = scenarios.loc[roles == "train"].assign(scenario_id=lambda t: t["scenario_id"].astype(str))
        by_group = [sorted(g["scenario_id"]) for _, g in groups.groupby("time_of_day", sort=True)]
    else:
        by_group = [train_ids]
    pools = [list(rng.permutation(group)) for group in by_group]
    order = [int(i) for i in rng.permutation(len(pools))]
    val: list[str] = []
    while len(val) < n_val:
        for i in order:
            if pools[i] and len(val) < n_val:
                val.append(str(pools[i].pop()))
    val_set = set(val)
    if "seed" in scenarios.columns:
        # scenarios flown from one seed (a fleet flown once per type) are one trajectory: all of them validate
        train_table = scenarios.loc[roles == "train"]
        seeds = dict(zip(train_table["scenario_id"].astype(str), train_table["seed"]))
        held = {seeds[s] for s in val_set}
        val_set |= {s for s, seed in seeds.items() if seed in held}
        val = sorted(val_set)
        if len(val_set) >= len(train_ids):
            raise DataError(f"scenarios.csv: holding out {n_val} validation seeds leaves no scenario to train on")
    return ScenarioSplit(
        train=tuple(s for s in train_ids if s not in val_set), val=tuple(sorted(val)), test=tuple(test_ids)
    )


def fit_scenario_records(scenarios: pd.DataFrame, split: ScenarioSplit) -> list[dict[str, Any]]:
    """config.json `dataset.fit_scenarios`: id, role, seed, start parameters and approach draws (scenarios.csv) of every train and
    validation scenario, so that an evaluation can refuse test scenarios the run has seen
    (`towerkit.evaluate.leakage`) whatever their id in another dataset."""
    table = scenarios.assign(scenario_id=scenarios["scenario_id"].astype(str)).set_index("scenario_id")
    records = []
    for role, ids in (("train", split.train), ("val", split.val)):
        for scenario_id in ids:
            row = table.loc[scenario_id]
            record: dict[str, Any] = {"scenario_id": scenario_id, "role": role}
            if "seed" in table.columns:
                record["seed"] = int(row["seed"])
            record.update({name: float(row[name]) for name in START_PARAMETERS if name in table.columns})
            record.update({
                name: (str(row[name]) if name == "family" else float(row[name]))
                for name in APPROACH_PARAMETERS if name in table.columns
            })
            records.append(record)
    return records
