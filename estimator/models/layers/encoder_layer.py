"""Post-LN Transformer encoder layer of the PatchTST encoders (attention, then a 1x1 feed-forward)."""

from __future__ import annotations

from torch import Tensor, nn

from estimator.models.layers.attention import MultiHeadSelfAttention
from estimator.models.layers.mlp import make_activation

__all__ = ["EncoderLayer"]


class EncoderLayer(nn.Module):
    """``x = LN1(x + Drop(Attn(x)))``; ``out = LN2(x + Drop(W2 Drop(act(W1 x))))`` on (B', N, D) tokens.

    The feed-forward is the authors' pointwise ``Conv1d(kernel 1)`` pair, written as ``nn.Linear`` (same parameters).
    """

    def __init__(self, d_model: int, n_heads: int, d_ff: int, dropout: float, activation: str = "gelu"):
        super().__init__()
        self.attention = MultiHeadSelfAttention(d_model, n_heads, dropout)
        self.norm1 = nn.LayerNorm(d_model)
        self.ffn_in = nn.Linear(d_model, d_ff)
        self.ffn_out = nn.Linear(d_ff, d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.act = make_activation(activation)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        """(B', N, D) -> (B', N, D)."""
        x = self.norm1(x + self.dropout(self.attention(x)))
        y = self.dropout(self.act(self.ffn_in(x)))
        y = self.dropout(self.ffn_out(y))
        return self.norm2(x + y)
