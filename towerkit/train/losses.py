"""Losses of the paper (Eq. 1 for the calibration nets, the estimator loss) and camera dropout.

All losses work on normalised runway-frame targets. Eq. 1 for camera i is

    Loss_i = L(aux_i, truth) + mean_{j != i, both detected} L(aux_i, stopgrad(aux_j))

The other cameras' aux outputs are detached: Loss_i then trains only camera i (as the paper phrases it, a term in
"the loss function of each calibration network"), the consistency target is the other camera's current estimate
rather than a compromise both nets drift towards (undetached, the pair term pulls both heads together with nothing
tying the midpoint to the truth), and the very same function serves add-camera, where the frozen cameras' aux
outputs are constants.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch

LossKind = Literal["mse", "huber", "l1"]


def elementwise_loss(pred: torch.Tensor, target: torch.Tensor, kind: LossKind, beta: float) -> torch.Tensor:
    """Per-sample loss averaged over the last (output) axis: (..., O), (..., O) -> (...)."""
    diff = pred - target
    if kind == "mse":
        loss = diff.square()
    elif kind == "l1":
        loss = diff.abs()
    else:  # huber (smooth L1): quadratic inside beta, linear outside; robust to the rare wild detection
        absolute = diff.abs()
        loss = torch.where(absolute < beta, 0.5 * diff.square() / beta, absolute - 0.5 * beta)
    return loss.mean(dim=-1)


def masked_mean(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Weighted mean that is 0 (not NaN) when no weight is set."""
    weights = weights.to(values.dtype)
    return (values * weights).sum() / weights.sum().clamp_min(1.0)


def calibration_loss(
    aux: torch.Tensor,
    target: torch.Tensor,
    detected: torch.Tensor,
    kind: LossKind,
    beta: float,
    consistency_weight: float = 1.0,
    cameras: Sequence[int] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Sum over `cameras` (slot indices; default all) of Eq. 1.

    aux (B, N, O) normalised aux predictions, target (B, O), detected (B, N) bool (which cameras gave a box).
    Returns (total, truth part, consistency part), each a scalar summed over the cameras.
    """
    n_slots = aux.shape[1]
    slots = list(range(n_slots)) if cameras is None else list(cameras)
    truth_terms = elementwise_loss(aux, target.unsqueeze(1), kind, beta)  # (B, N)
    detached = aux.detach()
    truth_total = aux.new_zeros(())
    consistency_total = aux.new_zeros(())
    for i in slots:
        truth_total = truth_total + masked_mean(truth_terms[:, i], detected[:, i])
        others = [j for j in range(n_slots) if j != i]
        if not others or consistency_weight == 0.0:
            continue
        pair = elementwise_loss(aux[:, i : i + 1], detached[:, others], kind, beta)  # (B, N - 1)
        both = detected[:, i : i + 1] & detected[:, others]
        consistency_total = consistency_total + masked_mean(pair, both)
    return truth_total + consistency_weight * consistency_total, truth_total, consistency_total


def estimator_loss(estimate: torch.Tensor, target: torch.Tensor, used: torch.Tensor, kind: LossKind, beta: float) -> torch.Tensor:
    """Mean loss of (B, O) predictions over the samples that use at least one camera ((B, N) used)."""
    return masked_mean(elementwise_loss(estimate, target, kind, beta), used.any(dim=1))


def drop_one_camera(
    detected: torch.Tensor, probability: float, generator: torch.Generator, per_batch: bool = False
) -> torch.Tensor:
    """Camera dropout (paper IV.C): remove one detected camera's vector so the estimator learns to do without it.

    per_batch=False: each sample with >= 2 detected cameras independently loses one of them (chosen uniformly)
    with `probability`. per_batch=True (the paper's wording): with `probability` the whole mini-batch loses the
    same randomly chosen camera, except in samples where it is the only one. Returns the views to use (a new
    tensor); never mutates.
    """
    batch, n_slots = detected.shape
    if probability <= 0.0 or n_slots < 2:
        return detected.clone()
    several = detected.sum(dim=1) >= 2
    if per_batch:
        if float(torch.rand((), generator=generator)) >= probability:
            return detected.clone()
        chosen = int(torch.randint(n_slots, (), generator=generator))
        drop = torch.zeros_like(detected)
        drop[:, chosen] = several & detected[:, chosen]
        return detected & ~drop
    apply = (torch.rand(batch, generator=generator) < probability) & several
    scores = torch.rand(batch, n_slots, generator=generator).masked_fill(~detected, -1.0)
    chosen = scores.argmax(dim=1)
    drop = torch.zeros_like(detected)
    drop[torch.arange(batch), chosen] = True
    return detected & ~(drop & apply.unsqueeze(1))
