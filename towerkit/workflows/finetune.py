"""`towerkit camera finetune`: a run's calibration nets fine-tuned on a recording with truth (towerkit.train.finetune),
the recording read and aligned as `towerkit evaluate --recorded` reads it, or an observations CSV as `camera add`
reads one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from towerkit.errors import DataError, ModelMismatchError
from towerkit.train.finetune import FinetuneConfig, FinetuneResult, finetune_calibration, frames_of_recording


def finetune_run(run_dir: Path, out_run_dir: Path, recorded: Path | None = None, observations: Path | None = None,
                 config: FinetuneConfig = FinetuneConfig(), notify: Any = print, reporter: Any = None) -> FinetuneResult:
    """Read the recording (or observations CSV) for the run's runway, cut it into blocks, fine-tune, write the run."""
    from towerkit.geo import RunwayFrame
    from towerkit.recorded import align_with_truth, load_recording
    from towerkit.train import read_config
    from towerkit.train.observations import block_roles, load_observations

    if (recorded is None) == (observations is None):
        raise DataError("give exactly one of --recorded RECORDING_DIR and --observations CSV")
    run = read_config(run_dir)
    airport = run.airport_descriptor()
    frame = RunwayFrame.of(airport, run.airport.runway)
    if recorded is not None:
        recording = load_recording(recorded)
        if (recording.meta.airport, recording.meta.runway) != (airport.icao, run.airport.runway):
            raise ModelMismatchError(f"{recorded / 'recording.yaml'}: recording is for {recording.meta.airport} "
                                     f"{recording.meta.runway}, the model for {airport.icao} {run.airport.runway}")
        frames, source = frames_of_recording(align_with_truth(recording, frame, notify)), f"recording {recorded}"
    else:
        frames, source = load_observations(observations, frame), f"observations {observations}"  # type: ignore[arg-type]
    return finetune_calibration(run_dir, frames, block_roles(frames), out_run_dir, source, config, reporter)


__all__ = ["finetune_run"]
