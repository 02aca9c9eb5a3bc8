"""Network configuration: the sizes of the paper's networks (section IV), frozen so a checkpoint can record it."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

#: Runway-frame target components, in this order; `with_height` adds the third.
TARGET_NAMES: tuple[str, str, str] = ("along_m", "cross_m", "up_m")


class NetworkConfig(BaseModel):
    """Sizes of the calibration nets, aux heads and coordinate estimator.

    Defaults are the paper's: Linear([4, 128, 128, 256]) per camera, its reverse as the aux head, and
    LSTM(256, 256, 2 layers) + Linear(256 -> outputs) as the estimator.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    calibration_hidden: tuple[Annotated[int, Field(gt=0, le=4096)], ...] = (128, 128)
    feature_dim: Annotated[int, Field(gt=0, le=4096)] = 256
    lstm_hidden: Annotated[int, Field(gt=0, le=4096)] = 256
    lstm_layers: Annotated[int, Field(ge=1, le=8)] = 2
    activation: Literal["relu", "silu", "gelu", "tanh"] = "silu"
    with_height: bool = False
    #: "none": the paper's estimator. "geometric": each calibration graph also computes what its box means by the
    #: camera's descriptor (towerkit.model.geometry), the estimator fuses those monocular points by weighted least
    #: squares and learns a correction to the fused point from everything the cameras' features hold. "relative":
    #: the same fused point, but the correction reads only how the views disagree with it and how far and how
    #: large the aircraft is, never where it is, so it cannot learn the approach path (issue 17).
    anchor: Literal["none", "geometric", "relative"] = "relative"
    #: The unit of the "relative" correction: "along_ray", the fused views' spread along their rays from the box
    #: widths alone (the default); "fused", the fused point's own spread (triangulation included). A fleet-trained
    #: model needs "fused": its range-from-width spread is widened by the fleet's size spread (towerkit.train.fit),
    #: which would blow an along-ray unit up ~10x at short range, where the triangulation is metres.
    correction_scale: Literal["along_ray", "fused"] = "along_ray"

    @property
    def anchored(self) -> bool:
        """Whether the calibration graphs carry the box's geometry (towerkit.model.geometry)."""
        return self.anchor != "none"

    @property
    def n_outputs(self) -> int:
        """2 (along, cross) or 3 (along, cross, up) regressed runway-frame components."""
        return 3 if self.with_height else 2

    @property
    def target_names(self) -> tuple[str, ...]:
        return TARGET_NAMES[: self.n_outputs]
