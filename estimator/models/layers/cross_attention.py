"""Multi-head attention with a separate key/value sequence and an optional causal mask (Transformer decoder).

Same parameters as :class:`~estimator.models.layers.attention.MultiHeadSelfAttention` (Q/K/V/O projections),
which it extends: ``attention(x)`` is self-attention, ``attention(x, context)`` cross-attention.
"""

from __future__ import annotations

import torch
from torch import Tensor

from estimator.models.layers.attention import MultiHeadSelfAttention

__all__ = ["MultiHeadAttention"]


class MultiHeadAttention(MultiHeadSelfAttention):
    """Softmax attention of queries ``x`` (B, Nq, D) over ``context`` (B, Nk, D) (default: ``x``)."""

    def forward(self, x: Tensor, context: Tensor | None = None, causal: bool = False) -> Tensor:
        """(B, Nq, D) -> (B, Nq, D); ``causal`` masks keys later than the query position (self-attention)."""
        context = x if context is None else context
        b, nq, d = x.shape
        nk = context.shape[1]
        h = self.n_heads
        q = self.q_proj(x).view(b, nq, h, d // h).transpose(1, 2)
        k = self.k_proj(context).view(b, nk, h, d // h).transpose(1, 2)
        v = self.v_proj(context).view(b, nk, h, d // h).transpose(1, 2)
        scores = torch.matmul(q, k.transpose(-1, -2)) * (d // h) ** -0.5
        if causal:
            mask = torch.ones(nq, nk, dtype=torch.bool, device=x.device).triu(1)
            scores = scores.masked_fill(mask, float("-inf"))
        weights = self.attn_dropout(torch.softmax(scores, dim=-1))
        return self.out_proj(torch.matmul(weights, v).transpose(1, 2).reshape(b, nq, d))
