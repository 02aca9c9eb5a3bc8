"""One training phase: shuffled mini-batches from preloaded tensors, Adam, warmup + cosine learning rate, gradient
clipping, validation after every epoch, early stopping that restores the best weights, and a wall-clock deadline.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from towerkit.model import PositionModel
from towerkit.train.config import PhaseConfig
from towerkit.train.progress import Reporter

#: (batch row indices) -> scalar loss for that mini-batch.
StepLoss = Callable[[torch.Tensor], torch.Tensor]
#: () -> (score to minimise, history rows for this epoch).
Validate = Callable[[], tuple[float, list[dict[str, Any]]]]


@dataclass
class PhaseOutcome:
    """What a phase did: epochs run, the best validation score and the epoch it came from (0 = starting point)."""

    name: str
    epochs_run: int = 0
    best_score: float = math.inf
    best_epoch: int = 0
    initial_score: float = math.nan
    stopped: str = "max epochs"
    seconds: float = 0.0
    history: list[dict[str, Any]] = field(default_factory=list)


def set_threads_and_seed(threads: int, seed: int) -> None:
    """Same seed + same data + same thread count -> bit-identical weights on CPU."""
    torch.set_num_threads(threads)
    torch.manual_seed(seed)


def lr_factor(step: int, total_steps: int, warmup_steps: int, min_ratio: float) -> float:
    """Linear warmup to 1, then cosine decay to `min_ratio` at `total_steps`."""
    if warmup_steps > 0 and step < warmup_steps:
        return (step + 1) / warmup_steps
    progress = min(1.0, (step - warmup_steps) / max(1, total_steps - warmup_steps))
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def adam(parameters: Sequence[torch.nn.Parameter], lr: float, weight_decay: float = 0.0) -> torch.optim.Adam:
    """Adam with the fused kernel where torch has one for these tensors (CPU float32 since torch 2.4; the same
    update to float rounding, ~4x faster on the estimator's LSTM weights), else the default implementation."""
    try:
        return torch.optim.Adam(parameters, lr=lr, weight_decay=weight_decay, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(parameters, lr=lr, weight_decay=weight_decay)


def _snapshot(model: PositionModel) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def run_phase(
    name: str,
    model: PositionModel,
    parameters: Sequence[torch.nn.Parameter],
    step_loss: StepLoss,
    validate: Validate,
    phase: PhaseConfig,
    n_train: int,
    batch_size: int,
    samples_per_epoch: int | None,
    rng: np.random.Generator,
    reporter: Reporter,
    deadline: float | None = None,
    grad_clip: float = 5.0,
    weight_decay: float = 0.0,
    validate_first: bool = False,
    on_epoch: Callable[[list[dict[str, Any]]], None] | None = None,
) -> PhaseOutcome:
    """Train `parameters` on `step_loss`, keep the weights with the lowest `validate()` score.

    With validate_first the starting weights are scored as epoch 0 and kept when no epoch beats them (so a
    fine-tune can never leave the model worse on validation than it found it). `on_epoch(rows)` receives each
    epoch's history rows as soon as they exist (e.g. to keep RUN/history.csv current during long runs).
    """
    outcome = PhaseOutcome(name)
    started = time.perf_counter()
    per_epoch = min(n_train, samples_per_epoch) if samples_per_epoch else n_train
    steps_per_epoch = max(1, math.ceil(per_epoch / batch_size))
    if phase.epochs == 0 or not parameters or n_train == 0:
        outcome.stopped = "skipped"
        return outcome
    reporter.start_phase(name, phase.epochs, steps_per_epoch)  # the bar covers the initial validation too
    best_state = _snapshot(model)
    if validate_first:
        score, rows = validate()
        outcome.initial_score = outcome.best_score = score
        outcome.history.extend({"phase": name, "epoch": 0, **row} for row in rows)
        if on_epoch is not None:
            on_epoch(outcome.history[-len(rows):])
    optimiser = adam(parameters, phase.lr, weight_decay)
    total_steps = phase.epochs * steps_per_epoch
    warmup = int(round(phase.warmup_epochs * steps_per_epoch))
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimiser, lambda step: lr_factor(step, total_steps, warmup, phase.min_lr_ratio)
    )
    since_best = 0
    for epoch in range(1, phase.epochs + 1):
        model.train()
        order = torch.from_numpy(rng.permutation(n_train)[:per_epoch])
        total, count, out_of_time = 0.0, 0, False
        lr_now = optimiser.param_groups[0]["lr"]
        for start in range(0, per_epoch, batch_size):
            index = order[start : start + batch_size]
            loss = step_loss(index)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(parameters, grad_clip)
            optimiser.step()
            scheduler.step()
            total += float(loss.detach()) * len(index)
            count += len(index)
            reporter.advance()
            if deadline is not None and time.perf_counter() > deadline:
                out_of_time = True
                break
        score, rows = validate()
        improved = score < outcome.best_score
        if improved:
            outcome.best_score, outcome.best_epoch, since_best = score, epoch, 0
            best_state = _snapshot(model)
        else:
            since_best += 1
        elapsed = time.perf_counter() - started
        common = {"phase": name, "epoch": epoch, "lr": lr_now, "train_loss": total / max(1, count), "elapsed_s": elapsed}
        new_rows = [{**common, **row} for row in rows]
        outcome.history.extend(new_rows)
        if on_epoch is not None:
            on_epoch(new_rows)
        reporter.end_epoch(name, epoch, {**(rows[0] if rows else {}), "improved": improved})
        outcome.epochs_run = epoch
        if out_of_time:
            outcome.stopped = "time budget"
            break
        if since_best >= phase.patience:
            outcome.stopped = f"early stop (no improvement in {phase.patience} epochs)"
            break
    model.load_state_dict(best_state)
    reporter.end_phase(name)
    outcome.seconds = time.perf_counter() - started
    return outcome
