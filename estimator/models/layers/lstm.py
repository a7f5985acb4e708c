"""LayerNorm LSTM cell and a stacked LSTM over a sequence (the authors' LSTM baselines, digest §2.3)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["LayerNormLSTMCell", "LayerNormLSTM"]


class LayerNormLSTMCell(nn.Module):
    """LSTM cell with LayerNorm on the input and recurrent gate pre-activations and on the cell state.

    ``gates = LN_ih(W_ih x) + LN_hh(W_hh h)`` (no linear biases: the LayerNorms carry them),
    ``c' = f*c + i*g``, ``h' = o * tanh(LN_c(c'))``. Shapes: x (B, in), h, c (B, hidden).
    """

    def __init__(self, input_size: int, hidden_size: int):
        super().__init__()
        self.hidden_size = int(hidden_size)
        self.weight_ih = nn.Linear(input_size, 4 * hidden_size, bias=False)
        self.weight_hh = nn.Linear(hidden_size, 4 * hidden_size, bias=False)
        self.norm_ih = nn.LayerNorm(4 * hidden_size)
        self.norm_hh = nn.LayerNorm(4 * hidden_size)
        self.norm_c = nn.LayerNorm(hidden_size)

    def forward(self, x: Tensor, state: tuple[Tensor, Tensor] | None = None) -> tuple[Tensor, Tensor]:
        """One step: returns the new ``(h, c)``."""
        if state is None:
            zeros = x.new_zeros(x.shape[0], self.hidden_size)
            state = (zeros, zeros)
        h, c = state
        gates = self.norm_ih(self.weight_ih(x)) + self.norm_hh(self.weight_hh(h))
        i, f, g, o = gates.chunk(4, dim=-1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(self.norm_c(c))
        return h, c


class LayerNormLSTM(nn.Module):
    """``num_layers`` stacked :class:`LayerNormLSTMCell` run over (B, L, in); returns outputs (B, L, H) and states."""

    def __init__(self, input_size: int, hidden_size: int, num_layers: int = 1):
        super().__init__()
        self.cells = nn.ModuleList(
            [LayerNormLSTMCell(input_size if k == 0 else hidden_size, hidden_size) for k in range(num_layers)]
        )

    def step(self, x: Tensor, states: list[tuple[Tensor, Tensor] | None]) -> tuple[Tensor, list]:
        """One time step through every layer: x (B, in) -> top h (B, H), new states."""
        new = []
        for cell, state in zip(self.cells, states, strict=True):
            h, c = cell(x, state)
            new.append((h, c))
            x = h
        return x, new

    def forward(self, x: Tensor, states: list | None = None) -> tuple[Tensor, list]:
        """(B, L, in) -> top-layer outputs (B, L, H) and the final states of every layer."""
        states = states if states is not None else [None] * len(self.cells)
        outs = []
        for t in range(x.shape[1]):
            h, states = self.step(x[:, t], states)
            outs.append(h)
        return torch.stack(outs, dim=1), states
