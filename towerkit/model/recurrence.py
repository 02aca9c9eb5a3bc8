"""A training-side evaluation of the estimator's nn.LSTM that does only the work its output needs.

The estimator reads the LSTM's top-layer output at step `length - 1` of each sample's compacted sequence
(towerkit.model.networks.compact_used). nn.LSTM runs every step for every sample: with camera dropout and the
virtual camera a training batch holds sequences of 1, 2 and 3 views padded to 3, and every first step multiplies
the zero initial state by the hidden-to-hidden weights. `lstm_last_output` gives the same numbers (to float
rounding; tested against nn.LSTM, outputs and gradients) from the same nn.LSTM parameters, but

- sorts the batch by length, so step t runs only on the samples that reach it (a prefix of the sorted batch);
- skips the hidden-to-hidden matmul and the forget gate at step 0 (h0 = c0 = 0);
- projects each layer's inputs of all its steps with one matmul.

The nn.LSTM module stays the model's (its weights are what the checkpoint holds and what the ONNX export reads);
only `CoordinateEstimator` with `fast_recurrence` set calls this (the trainer sets it, `fast_recurrence(model)`),
so inference, `TorchPositioner` and the export run nn.LSTM itself.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn


def supports(lstm: nn.LSTM) -> bool:
    """Whether `lstm_last_output` reproduces this LSTM (unidirectional, no projection, no inter-layer dropout in
    training, batch_first, biases)."""
    return (lstm.batch_first and not lstm.bidirectional and lstm.proj_size == 0 and lstm.bias
            and (lstm.dropout == 0.0 or not lstm.training))


def lstm_last_output(lstm: nn.LSTM, sequence: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """(B, T, I) batch-first sequence, (B,) lengths -> (B, H): the top layer's output at step
    clamp(length, 1, T) - 1 of `lstm(sequence)` with zero initial state (a length 0 is read at step 0, as the
    estimator does)."""
    batch, n_steps = sequence.shape[0], sequence.shape[1]
    hidden = lstm.hidden_size
    if batch == 0:
        return sequence.new_zeros(0, hidden)
    steps = lengths.round().long().clamp(1, n_steps)
    order = torch.argsort(steps, descending=True, stable=True)
    # counts[t]: samples that reach step t (a prefix of the sorted batch); counts[T] = 0
    reach = torch.bincount(steps, minlength=n_steps + 1).flip(0).cumsum(0).flip(0)[1:].tolist()
    n_used = sum(1 for n in reach if n > 0)
    counts = reach[:n_used] + [0]
    ordered = sequence.index_select(0, order)
    layer_input = [ordered[: counts[t], t] for t in range(n_used)]
    for layer in range(lstm.num_layers):
        w_ih = getattr(lstm, f"weight_ih_l{layer}")
        w_hh = getattr(lstm, f"weight_hh_l{layer}")
        bias = getattr(lstm, f"bias_ih_l{layer}") + getattr(lstm, f"bias_hh_l{layer}")
        projected = torch.addmm(bias, torch.cat(layer_input, dim=0), w_ih.t()).split(counts[:n_used], dim=0)
        outputs: list[torch.Tensor] = []
        h = c = projected[0]  # placeholders, replaced at step 0
        for t in range(n_used):
            n = counts[t]
            if t == 0:
                # h0 = c0 = 0: no hidden-to-hidden product, and the forget gate multiplies zero
                gates = projected[0]
                i = torch.sigmoid(gates[:, :hidden])
                g = torch.tanh(gates[:, 2 * hidden : 3 * hidden])
                o = torch.sigmoid(gates[:, 3 * hidden :])
                c = i * g
            else:
                gates = torch.addmm(projected[t], h[:n], w_hh.t())
                i, f, g, o = gates.chunk(4, dim=1)
                c = torch.sigmoid(f) * c[:n] + torch.sigmoid(i) * torch.tanh(g)
                o = torch.sigmoid(o)
            h = o * torch.tanh(c)
            outputs.append(h)
        layer_input = outputs
    last = torch.cat([layer_input[t][counts[t + 1] : counts[t]] for t in reversed(range(n_used))], dim=0)
    inverse = torch.empty_like(order)
    inverse[order] = torch.arange(batch, device=order.device)
    return last.index_select(0, inverse)


@contextmanager
def fast_recurrence(*estimators: nn.Module) -> Iterator[None]:
    """Within the block, each `CoordinateEstimator` runs its LSTM through `lstm_last_output` (training and the
    trainer's validation); restored afterwards, so what leaves the trainer runs nn.LSTM."""
    previous = [getattr(e, "fast_recurrence", False) for e in estimators]
    for estimator in estimators:
        estimator.fast_recurrence = True
    try:
        yield
    finally:
        for estimator, value in zip(estimators, previous):
            estimator.fast_recurrence = value
