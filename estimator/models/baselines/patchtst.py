"""PatchTST and PatchTST-Gaussian with the channel-mixing projection and modified RevIN (paper §IV-C, digest §2.3).

One channel-independent :class:`~estimator.models.layers.patch_encoder.PatchTSTEncoder` shared by all 4n channels
of x' (FDN uses four, one per modality), RevIN over time with the inverse applied to the latents, a channel mixer
``Linear(4n -> 6)`` and flattened linear heads shared across the wrench channels (FDN's head layer). PatchTST:
one head, MSE (470,266 parameters for n = 6). PatchTST-Gaussian: ``mu`` and ``logvar`` heads (logvar clamped to
[-10, 2]), Gaussian NLL on the full wrench (534,366 parameters).
"""

from __future__ import annotations

from torch import Tensor, nn

from estimator.models.baselines.base import BaselineModel
from estimator.models.baselines.config import PatchTSTConfig
from estimator.models.layers.heads import FlattenLinearHeads
from estimator.models.layers.patch_encoder import PatchTSTEncoder
from estimator.models.layers.revin import revin_denormalize_latents, revin_normalize

__all__ = ["PatchTST"]


class PatchTST(BaselineModel):
    """PatchTST (``config.gaussian=False``) or PatchTST-Gaussian (``True``)."""

    def __init__(self, config: PatchTSTConfig | None = None, seed: int | None = None):
        config = config if config is not None else PatchTSTConfig()
        super().__init__(config)
        self.output = "gaussian" if config.gaussian else "sequence"
        c = config
        self.encoder = PatchTSTEncoder(c.seq_len, c.patch_len, c.d_model, c.n_heads, c.e_layers, c.d_ff, c.dropout,
                                       c.activation, circular=c.circular_patch_embedding)
        self.channel_mixer = nn.Linear(c.n_features, c.n_outputs)
        names = ("mu", "logvar") if c.gaussian else ("trend",)
        self.heads = FlattenLinearHeads(c.n_patches * c.d_model, c.pred_len, c.dropout, names)
        self.finish_init(seed)

    def predict(self, xp: Tensor):  # noqa: ANN201
        c = self.config
        if c.use_revin:
            xp, mean, std = revin_normalize(xp)
        z = self.encoder(xp)  # (B, 4n, N, D)
        if c.use_revin:
            z = revin_denormalize_latents(z, mean, std)
        z = self.channel_mixer(z.transpose(1, 3)).transpose(1, 3)  # (B, 6, N, D)
        heads = self.heads(z)
        if c.gaussian:
            return heads["mu"], heads["logvar"].clamp(c.logvar_min, c.logvar_max)
        return heads["trend"]
