"""Post-LN Transformer decoder layer (causal self-attention, cross-attention, 1x1 feed-forward)."""

from __future__ import annotations

from torch import Tensor, nn

from estimator.models.layers.cross_attention import MultiHeadAttention
from estimator.models.layers.mlp import make_activation

__all__ = ["DecoderLayer"]


class DecoderLayer(nn.Module):
    """``x = LN1(x + Drop(SelfAttn_causal(x)))``; ``x = LN2(x + Drop(CrossAttn(x, memory)))``;
    ``out = LN3(x + Drop(W2 Drop(act(W1 x))))`` on (B, N, D) tokens (the Informer decoder layer)."""

    def __init__(self, d_model: int, n_heads: int, d_ff: int, dropout: float, activation: str = "gelu"):
        super().__init__()
        self.self_attention = MultiHeadAttention(d_model, n_heads, dropout)
        self.cross_attention = MultiHeadAttention(d_model, n_heads, dropout)
        self.norm1 = nn.LayerNorm(d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.norm3 = nn.LayerNorm(d_model)
        self.ffn_in = nn.Linear(d_model, d_ff)
        self.ffn_out = nn.Linear(d_ff, d_model)
        self.act = make_activation(activation)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor, memory: Tensor) -> Tensor:
        """x (B, N, D) decoder tokens, memory (B, M, D) encoder output -> (B, N, D)."""
        x = self.norm1(x + self.dropout(self.self_attention(x, causal=True)))
        x = self.norm2(x + self.dropout(self.cross_attention(x, memory)))
        y = self.dropout(self.act(self.ffn_in(x)))
        y = self.dropout(self.ffn_out(y))
        return self.norm3(x + y)
