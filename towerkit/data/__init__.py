"""The dataset layer: the directory's schema, its reader and writer, and the one pivot into frame-sets
(docs/DATASET.md). Below the simulator, training and evaluation, which all go through it; no torch, no sim.

    from towerkit.data import load_dataset

    dataset = load_dataset("data/wsss")          # validated; DataError naming file and rule otherwise
    frames = dataset.frames.with_any_detection()  # (S, N, 4) boxes + (S, N) detected, one slot per camera
"""

from towerkit.data.dataset import MIXED_FLEET, Dataset, load_dataset, write_dataset
from towerkit.data.frames import BOX_FIELDS, TRUE_BOX_FIELDS, FrameSets, SlotBoxes, pivot_boxes
from towerkit.data.schema import BOX_COLUMNS, SCENARIO_COLUMNS, SCHEMA_VERSION, TRUTH_COLUMNS
from towerkit.data.tables import quantise_values

__all__ = [
    "BOX_COLUMNS", "BOX_FIELDS", "MIXED_FLEET", "SCENARIO_COLUMNS", "SCHEMA_VERSION", "TRUE_BOX_FIELDS", "TRUTH_COLUMNS", "Dataset",
    "FrameSets", "SlotBoxes", "load_dataset", "pivot_boxes", "quantise_values", "write_dataset",
]
