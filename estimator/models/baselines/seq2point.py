"""Sequence-to-point estimators x'_{t-L+1..t} -> W_t: LayerNorm LSTM and the channel-axis CNN (digest §2.3)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from estimator.models.baselines.base import BaselineModel
from estimator.models.baselines.config import CNNConfig, LSTMConfig
from estimator.models.layers.lstm import LayerNormLSTM

__all__ = ["LSTMEstimator", "CNNEstimator"]


class LSTMEstimator(BaselineModel):
    """LN-LSTM (4n -> D) over the history, ``Linear(D -> 6)`` on the last hidden state (80,902 parameters)."""

    output = "point"

    def __init__(self, config: LSTMConfig | None = None, seed: int | None = None):
        config = config if config is not None else LSTMConfig()
        super().__init__(config)
        self.lstm = LayerNormLSTM(config.n_features, config.d_model, config.e_layers)
        self.head = nn.Linear(config.d_model, config.n_outputs)
        self.finish_init(seed)

    def predict(self, xp: Tensor) -> Tensor:
        states = [None] * len(self.lstm.cells)
        h = None
        for t in range(xp.shape[1]):
            h, states = self.lstm.step(xp[:, t], states)
        return self.head(h)


class CNNEstimator(BaselineModel):
    """Conv2d blocks over the **input-channel axis** of the (4n x L) history image (kernels (k, 1), same padding,
    BatchNorm + ReLU), AvgPool (2, 1) stride 1 on that axis, mean over time, ``Linear(C_last (4n - 1) -> 6)``
    (81,766 parameters for n = 6)."""

    output = "point"

    def __init__(self, config: CNNConfig | None = None, seed: int | None = None):
        config = config if config is not None else CNNConfig()
        if len(config.conv_channels) != len(config.conv_kernels):
            raise ValueError(f"CNNConfig: conv_channels {config.conv_channels} and conv_kernels "
                             f"{config.conv_kernels} must have the same length")
        super().__init__(config)
        blocks: list[nn.Module] = []
        c_in = 1
        for c_out, k in zip(config.conv_channels, config.conv_kernels, strict=True):
            blocks += [nn.Conv2d(c_in, c_out, (k, 1), padding=(k // 2, 0)), nn.BatchNorm2d(c_out), nn.ReLU()]
            c_in = c_out
        self.convs = nn.Sequential(*blocks)
        self.pool = nn.AvgPool2d((2, 1), stride=1)
        self.head = nn.Linear(c_in * (config.n_features - 1), config.n_outputs)
        self.finish_init(seed)

    def predict(self, xp: Tensor) -> Tensor:
        img = xp.transpose(1, 2)[:, None]  # (B, 1, 4n, L)
        z = self.pool(self.convs(img)).mean(dim=-1)  # (B, C, 4n - 1)
        return self.head(z.flatten(1))

    @torch.no_grad()
    def sliding_estimates(self, x_norm: Tensor, chunk: int = 4096) -> Tensor:
        """W_t estimates (N - L + 1, 6) of every stride-1 window of one z-scored episode ``x_norm`` (N, 5n).

        Exact shortcut for evaluation (eval mode): no layer mixes time steps (kernels (k, 1), BatchNorm with running
        statistics, ReLU, channel-axis pooling), so the per-step features are computed once per sample and the
        window's mean over time is a moving average; row j equals ``forward`` on rows ``[j, j + L)``.
        """
        if self.training:
            raise RuntimeError("CNNEstimator.sliding_estimates needs eval mode (BatchNorm running statistics)")
        xp = self.inputs(x_norm.float()[None])[0]  # (N, 4n)
        feats = []
        for start in range(0, xp.shape[0], chunk):
            img = xp[start:start + chunk].T[None, None]  # (1, 1, 4n, n)
            feats.append(self.pool(self.convs(img))[0].flatten(0, 1).T)  # (n, C (4n - 1))
        f = torch.cat(feats).double()
        L = self.config.seq_len
        csum = torch.cat([f.new_zeros(1, f.shape[1]), f.cumsum(0)])
        means = (csum[L:] - csum[:-L]) / L  # (N - L + 1, F)
        return self.head(means.float())
