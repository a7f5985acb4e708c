"""Sequence-to-sequence forecasters x'_{t-L+1..t} -> W_{t+1..t+T}: LSTM encoder-decoder and the Transformer
encoder-decoder with generative inference (digest §2.3)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from estimator.models.baselines.base import BaselineModel
from estimator.models.baselines.config import LSTMEncDecConfig, TransformerConfig
from estimator.models.layers.decoder_layer import DecoderLayer
from estimator.models.layers.embedding import TokenEmbedding, sinusoidal_positional_encoding
from estimator.models.layers.encoder_layer import EncoderLayer
from estimator.models.layers.lstm import LayerNormLSTM

__all__ = ["LSTMEncDec", "TransformerEncDec"]


class LSTMEncDec(BaselineModel):
    """LN-LSTM encoder over x' (4n -> D); LN-LSTM decoder (6 -> D) started from the encoder state and a zero token,
    fed back its own previous output for T steps (autoregressive); ``Linear(D -> 6)`` (151,814 parameters)."""

    def __init__(self, config: LSTMEncDecConfig | None = None, seed: int | None = None):
        config = config if config is not None else LSTMEncDecConfig()
        super().__init__(config)
        self.encoder = LayerNormLSTM(config.n_features, config.d_model, config.e_layers)
        self.decoder = LayerNormLSTM(config.n_outputs, config.d_model, config.e_layers)
        self.head = nn.Linear(config.d_model, config.n_outputs)
        self.finish_init(seed)

    def predict(self, xp: Tensor) -> Tensor:
        _, states = self.encoder(xp)
        token = xp.new_zeros(xp.shape[0], self.config.n_outputs)
        outs = []
        for _ in range(self.config.pred_len):
            h, states = self.decoder.step(token, states)
            token = self.head(h)
            outs.append(token)
        return torch.stack(outs, dim=1)


class TransformerEncDec(BaselineModel):
    """Vanilla Transformer with Informer-style generative inference (680,838 parameters).

    Encoder: ``TokenEmbedding`` (Conv1d 4n -> D over time, kernel 3, circular) + sinusoidal PE + ``e_layers`` post-LN
    layers + LayerNorm. Decoder input: the last ``label_len`` rows of x' followed by T zero rows, embedded the same
    way; ``d_layers`` decoder layers (causal self-attention, cross-attention) + LayerNorm; ``Linear(D -> 6)`` on the
    last T positions, all produced in one pass.
    """

    def __init__(self, config: TransformerConfig | None = None, seed: int | None = None):
        config = config if config is not None else TransformerConfig()
        super().__init__(config)
        c = config
        self.enc_embedding = TokenEmbedding(c.n_features, c.d_model, circular=True)
        self.dec_embedding = TokenEmbedding(c.n_features, c.d_model, circular=True)
        n_pos = max(c.seq_len, c.label_len + c.pred_len)
        self.register_buffer("positional_encoding", sinusoidal_positional_encoding(n_pos, c.d_model), persistent=False)
        self.dropout = nn.Dropout(c.dropout)
        self.encoder_layers = nn.ModuleList(
            [EncoderLayer(c.d_model, c.n_heads, c.d_ff, c.dropout, c.activation) for _ in range(c.e_layers)])
        self.encoder_norm = nn.LayerNorm(c.d_model)
        self.decoder_layers = nn.ModuleList(
            [DecoderLayer(c.d_model, c.n_heads, c.d_ff, c.dropout, c.activation) for _ in range(c.d_layers)])
        self.decoder_norm = nn.LayerNorm(c.d_model)
        self.projection = nn.Linear(c.d_model, c.n_outputs)
        self.finish_init(seed)

    def predict(self, xp: Tensor) -> Tensor:
        c = self.config
        pe = self.positional_encoding
        h = self.dropout(self.enc_embedding(xp) + pe[: xp.shape[1]])
        for layer in self.encoder_layers:
            h = layer(h)
        memory = self.encoder_norm(h)
        dec_in = torch.cat([xp[:, -c.label_len:], xp.new_zeros(xp.shape[0], c.pred_len, xp.shape[2])], dim=1)
        d = self.dropout(self.dec_embedding(dec_in) + pe[: dec_in.shape[1]])
        for layer in self.decoder_layers:
            d = layer(d, memory)
        d = self.decoder_norm(d)
        return self.projection(d[:, -c.pred_len:])
