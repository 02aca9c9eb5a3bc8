"""Training (paper IV.B-C), add/remove camera, checkpoints and torch inference.

Example::

    from towerkit.descriptors import Registry
    from towerkit.train import TorchPositioner, TrainConfig, load_dataset, resolve_airport, train

    dataset = load_dataset("data/wsss")
    airport, runway = resolve_airport(dataset, Registry.default())
    result = train(dataset, airport, runway, "runs/wsss", TrainConfig(seed=0))
    print(result.metrics["test"]["mean_error_m"])
    position = TorchPositioner.load("runs/wsss").predict({"wsss-cam1": (1010.2, 533.0, 9.1, 3.4)})  # runway metres
"""

from towerkit.data import Dataset, FrameSets, load_dataset  # the data layer's, re-exported for the example above
from towerkit.train.camera_ops import AddCameraResult, add_camera, remove_camera
from towerkit.train.checkpoint import RunConfig, load_run, read_config, save_run
from towerkit.train.config import AddCameraConfig, PhaseConfig, TrainConfig
from towerkit.train.fit import TrainResult, train
from towerkit.train.observations import load_observations
from towerkit.train.positioner import TorchPositioner
from towerkit.train.progress import RichReporter, SilentReporter
from towerkit.train.resolve import resolve_airport

__all__ = [
    "AddCameraConfig", "AddCameraResult", "Dataset", "FrameSets", "PhaseConfig", "RichReporter", "RunConfig",
    "SilentReporter", "TorchPositioner", "TrainConfig", "TrainResult", "add_camera",
    "load_dataset", "load_observations", "load_run", "read_config", "remove_camera", "resolve_airport", "save_run",
    "train",
]
