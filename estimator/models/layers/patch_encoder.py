"""Channel-independent PatchTST encoder (digest §1.5): patches -> token embedding + PE -> post-LN layers -> LN."""

from __future__ import annotations

from torch import Tensor, nn

from estimator.models.layers.embedding import TokenEmbedding, make_patches, sinusoidal_positional_encoding
from estimator.models.layers.encoder_layer import EncoderLayer

__all__ = ["PatchTSTEncoder"]


class PatchTSTEncoder(nn.Module):
    """Encode each channel of (B, L, C) into N patch tokens of width D: output (B, C, N, D).

    Args:
        seq_len: L. patch_len: P (= stride). d_model: D. n_heads, e_layers, d_ff, dropout, activation: layer sizes.
        circular: circular (authors) or zero padding of the token-embedding conv across patches.
    """

    def __init__(self, seq_len: int, patch_len: int, d_model: int, n_heads: int, e_layers: int, d_ff: int,
                 dropout: float, activation: str = "gelu", circular: bool = True):
        super().__init__()
        self.patch_len = int(patch_len)
        self.n_patches = (seq_len - patch_len) // patch_len + 2
        self.token_embedding = TokenEmbedding(patch_len, d_model, circular=circular)
        self.register_buffer("positional_encoding", sinusoidal_positional_encoding(self.n_patches, d_model),
                             persistent=False)
        self.embedding_dropout = nn.Dropout(dropout)
        self.layers = nn.ModuleList(
            [EncoderLayer(d_model, n_heads, d_ff, dropout, activation) for _ in range(e_layers)]
        )
        self.norm = nn.LayerNorm(d_model)

    def forward(self, x: Tensor) -> Tensor:
        """(B, L, C) -> (B, C, N, D)."""
        b, _, c = x.shape
        tokens = self.token_embedding(make_patches(x, self.patch_len)) + self.positional_encoding
        h = self.embedding_dropout(tokens)
        for layer in self.layers:
            h = layer(h)
        h = self.norm(h)
        return h.reshape(b, c, self.n_patches, -1)
