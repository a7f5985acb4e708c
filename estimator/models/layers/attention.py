"""Full multi-head self-attention with separate Q/K/V/O projections (no mask), as the PatchTST encoders use."""

from __future__ import annotations

import torch
from torch import Tensor, nn

__all__ = ["MultiHeadSelfAttention"]


class MultiHeadSelfAttention(nn.Module):
    """Softmax attention over tokens, scale 1/sqrt(d_model / n_heads), dropout on the attention weights."""

    def __init__(self, d_model: int, n_heads: int, dropout: float):
        super().__init__()
        if d_model % n_heads:
            raise ValueError(f"MultiHeadSelfAttention: d_model={d_model} not divisible by n_heads={n_heads}")
        self.n_heads = int(n_heads)
        self.q_proj = nn.Linear(d_model, d_model)
        self.k_proj = nn.Linear(d_model, d_model)
        self.v_proj = nn.Linear(d_model, d_model)
        self.out_proj = nn.Linear(d_model, d_model)
        self.attn_dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        """(B', N, D) -> (B', N, D)."""
        b, n, d = x.shape
        h = self.n_heads
        q = self.q_proj(x).view(b, n, h, d // h).transpose(1, 2)  # (B', H, N, E)
        k = self.k_proj(x).view(b, n, h, d // h).transpose(1, 2)
        v = self.v_proj(x).view(b, n, h, d // h).transpose(1, 2)
        scores = torch.matmul(q, k.transpose(-1, -2)) * (d // h) ** -0.5
        weights = self.attn_dropout(torch.softmax(scores, dim=-1))
        out = torch.matmul(weights, v).transpose(1, 2).reshape(b, n, d)
        return self.out_proj(out)
