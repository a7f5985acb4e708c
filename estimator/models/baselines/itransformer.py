"""iTransformer with the channel-mixing projection and modified RevIN (paper §IV-C, digest §2.3).

Each input variate's history is one token (``Linear(L -> D)``); post-LN encoder layers attend across the 4n variate
tokens; RevIN statistics de-normalise the tokens; ``Linear(4n -> 6)`` mixes variates into wrench channels and
``Linear(D -> T)`` projects each to the horizon (422,778 parameters for n = 6).
"""

from __future__ import annotations

from torch import Tensor, nn

from estimator.models.baselines.base import BaselineModel
from estimator.models.baselines.config import ITransformerConfig
from estimator.models.layers.encoder_layer import EncoderLayer
from estimator.models.layers.revin import revin_denormalize_latents, revin_normalize

__all__ = ["ITransformer"]


class ITransformer(BaselineModel):
    """iTransformer forecaster x' (B, L, 4n) -> (B, T, 6)."""

    def __init__(self, config: ITransformerConfig | None = None, seed: int | None = None):
        config = config if config is not None else ITransformerConfig()
        super().__init__(config)
        c = config
        self.embedding = nn.Linear(c.seq_len, c.d_model)
        self.embedding_dropout = nn.Dropout(c.dropout)
        self.layers = nn.ModuleList(
            [EncoderLayer(c.d_model, c.n_heads, c.d_ff, c.dropout, c.activation) for _ in range(c.e_layers)])
        self.norm = nn.LayerNorm(c.d_model)
        self.channel_mixer = nn.Linear(c.n_features, c.n_outputs)
        self.projection = nn.Linear(c.d_model, c.pred_len)
        self.finish_init(seed)

    def predict(self, xp: Tensor) -> Tensor:
        c = self.config
        if c.use_revin:
            xp, mean, std = revin_normalize(xp)
        h = self.embedding_dropout(self.embedding(xp.transpose(1, 2)))  # (B, 4n, D)
        for layer in self.layers:
            h = layer(h)
        h = self.norm(h)
        if c.use_revin:
            h = revin_denormalize_latents(h[:, :, None, :], mean, std)[:, :, 0, :]
        h = self.channel_mixer(h.transpose(1, 2)).transpose(1, 2)  # (B, 6, D)
        return self.projection(h).transpose(1, 2)  # (B, T, 6)
