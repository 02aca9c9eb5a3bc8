"""Training configuration (frozen; recorded in the checkpoint's config.json)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from towerkit.camera.usable import ONLY_WHEN_ALONE_PX
from towerkit.train.losses import LossKind

PositiveInt = Annotated[int, Field(gt=0)]
Rate = Annotated[float, Field(gt=0.0, le=1.0)]


class PhaseConfig(BaseModel):
    """One stage of the schedule: at most `epochs` epochs, cosine-decayed learning rate, early stopping."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    epochs: Annotated[int, Field(ge=0)]
    lr: Rate
    min_lr_ratio: Annotated[float, Field(gt=0.0, le=1.0)] = 0.02
    warmup_epochs: Annotated[float, Field(ge=0.0)] = 0.5
    patience: Annotated[int, Field(ge=1)] = 8


class RunSettings(BaseModel):
    """What every training run shares: seeds and threads, batch sizes, the held-out split, the loss, clipping and
    the wall-clock budget."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    seed: int = 0
    threads: Annotated[int, Field(ge=1, le=256)] = 2
    batch_size: PositiveInt = 512
    eval_batch_size: PositiveInt = 8192
    val_scenarios: Annotated[int, Field(ge=0)] = 3
    #: The validation after every epoch (early stopping, the best epoch, history.csv) reads every k-th validation
    #: frame-set, k = n // epoch_val_frames (at least 1; at 30 fps neighbours are near-duplicates): ~4x fewer on the
    #: benchmark's 3 validation approaches, all of a small set. None: all. The final figures (config.json) read all.
    epoch_val_frames: PositiveInt | None = 4096
    loss: LossKind = "huber"
    #: Huber threshold in normalised target units (about 0.01 std = tens of metres along track).
    huber_beta: Annotated[float, Field(gt=0.0)] = 0.01
    #: Weight of Eq. 1's cross-view consistency term.
    consistency_weight: Annotated[float, Field(ge=0.0)] = 1.0
    grad_clip: Annotated[float, Field(gt=0.0)] = 5.0
    #: Wall-clock budget for the whole schedule (None = no limit). Runs that hit it are no longer bit-reproducible.
    max_minutes: Annotated[float, Field(gt=0.0)] | None = None


class TrainConfig(RunSettings):
    """The full schedule: calibration nets + aux heads (Eq. 1), then the estimator with camera dropout, then an
    optional joint fine-tune of everything at a lower learning rate."""

    #: Frames drawn (without replacement) per epoch; None = every training frame-set. At 30 fps neighbouring
    #: frames are near-duplicates, so shorter epochs mostly buy more frequent validation and early stopping.
    samples_per_epoch: PositiveInt | None = 50_000
    #: The schedule measured on the 25-scenario WSSS benchmark (docs/TRAINING.md): the calibration phase is cheap
    #: and a long one makes much better single-camera features; the estimator improves slowly with the frame-sets
    #: it has seen: issue 15 cut its 80 epochs to 60 on the development seed's validation (40 left the 2 and 10 NM
    #: bins 4-6 % worse; docs/TRAINING.md, "Training in minutes"). The joint fine-tune is off by default: after the
    #: long schedule it never beat its starting point (FINETUNE enables it).
    calibration: PhaseConfig = PhaseConfig(epochs=20, lr=2e-3, patience=6)
    estimator: PhaseConfig = PhaseConfig(epochs=60, lr=1e-3, patience=16)
    finetune: PhaseConfig = PhaseConfig(epochs=0, lr=3e-4, warmup_epochs=0.0, patience=4)
    #: Aux-head loss weight during the joint fine-tune (keeps the features camera-independent for add-camera).
    finetune_aux_weight: Annotated[float, Field(ge=0.0)] = 0.1
    camera_dropout: Annotated[float, Field(ge=0.0, le=1.0)] = 0.5
    camera_dropout_mode: Literal["sample", "batch"] = "sample"
    #: Probability that a sample gets one extra, re-jittered view of a detected camera at a random sequence position
    #: (towerkit.train.augment): the estimator then handles more cameras than it was trained with (add-camera).
    virtual_camera: Annotated[float, Field(ge=0.0, le=1.0)] = 0.3
    weight_decay: Annotated[float, Field(ge=0.0)] = 0.0


#: The optional joint fine-tune phase (`towerkit train --finetune`).
FINETUNE = PhaseConfig(epochs=10, lr=3e-4, warmup_epochs=0.0, patience=4)


class AddCameraConfig(RunSettings):
    """Training of one new camera's calibration net + aux head against the frozen rest."""

    samples_per_epoch: PositiveInt | None = 40_000
    #: Stage 1, Eq. 1 only (aux truth + consistency with the frozen cameras' aux heads), as the original cameras
    #: were trained before the estimator saw them: cheap (only the new net runs), and it gives the new camera
    #: features of the kind the frozen estimator learned to read (measured: without it the usable range chosen for
    #: wsss-cam3 was "only when alone"; docs/TRAINING.md). 0 epochs skips it. 5 epochs (was 20, early-stopped
    #: after 13): issue 15, chosen on the development seed's validation for both estimators (docs/TRAINING.md).
    calibration: PhaseConfig = PhaseConfig(epochs=5, lr=2e-3, patience=3)
    calibration_samples_per_epoch: PositiveInt | None = 50_000
    #: Stage 2: Eq. 1 plus the frozen estimator's loss (below), the alignment of the new features to what the
    #: frozen estimator reads.
    phase: PhaseConfig = PhaseConfig(epochs=7, lr=2e-3, patience=3)
    #: "auto": stage 2 runs only when the frozen estimator reads the calibration nets' learned features (the
    #: paper's network, `anchor` none or geometric). A "relative" estimator reads only each view's geometry; its one
    #: trainable link to the new camera, the 3-angle pose correction, was measured not to gain from stage 2 on the
    #: development seed (exact descriptor: the starting point kept; a descriptor 0.2 / 0.15 deg off: no bin
    #: better; docs/TRAINING.md), so the stage is skipped. "always": run it anyway.
    estimator_alignment: Literal["auto", "always"] = "auto"
    #: Weight of the frozen estimator's loss (fed the new camera with a random subset of the others).
    estimator_weight: Annotated[float, Field(ge=0.0)] = 2.0
    #: Probability that each other camera is in that subset (0: the new camera alone only; 1: always with all).
    others_keep: Annotated[float, Field(ge=0.0, le=1.0)] = 0.7
    #: Start the new calibration net + aux head from this existing camera's weights instead of a fresh init.
    init_from: str | None = None
    #: Choose the new camera's usable range (towerkit.camera.usable) on validation frames: with the estimator
    #: frozen, a camera whose far-range view disagrees with the original cameras is better left out there. The
    #: chosen width leaves no distance bin worse than without the camera; the last candidate = "only when alone".
    usable_range: bool = True
    min_box_width_candidates_px: tuple[Annotated[float, Field(ge=0.0)], ...] = (
        0.0, 6.0, 8.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 18.0, 20.0, 25.0, 30.0, ONLY_WHEN_ALONE_PX)
    usable_bin_tolerance_m: Annotated[float, Field(ge=0.0)] = 1.0
    usable_bin_tolerance_frac: Annotated[float, Field(ge=0.0)] = 0.02
    usable_prefer_within_frac: Annotated[float, Field(ge=0.0)] = 0.03
