"""LayerNorm MLP used as the q0 (initial joint position) encoder."""

from __future__ import annotations

from torch import Tensor, nn

__all__ = ["LayerNormMLP", "make_activation"]


def make_activation(name: str) -> nn.Module:
    """'gelu' (exact erf form, as the authors) or 'relu'."""
    if name == "gelu":
        return nn.GELU()
    if name == "relu":
        return nn.ReLU()
    raise ValueError(f"unknown activation {name!r}; expected 'gelu' or 'relu'")


class LayerNormMLP(nn.Module):
    """``Linear(in->hidden) -> LayerNorm -> act -> Dropout -> Linear(hidden->out)`` on the last axis."""

    def __init__(self, in_features: int, out_features: int, hidden: int, dropout: float, activation: str = "gelu"):
        super().__init__()
        self.fc_in = nn.Linear(in_features, hidden)
        self.norm = nn.LayerNorm(hidden)
        self.act = make_activation(activation)
        self.dropout = nn.Dropout(dropout)
        self.fc_out = nn.Linear(hidden, out_features)

    def forward(self, x: Tensor) -> Tensor:
        """(..., in_features) -> (..., out_features)."""
        return self.fc_out(self.dropout(self.act(self.norm(self.fc_in(x)))))
