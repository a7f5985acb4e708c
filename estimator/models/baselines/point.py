"""Point-to-point estimators x'_t -> W_t: MINN (an MLP) and the normalised RBF network (digest §2.3)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from estimator.models.baselines.base import BaselineModel
from estimator.models.baselines.config import MINNConfig, RBFConfig
from estimator.models.layers.mlp import make_activation

__all__ = ["MINN", "RBFNetwork"]


class MINN(BaselineModel):
    """``Linear(4n -> D) - act - ... - Linear(D -> 6)`` on the last input row (3,974 parameters for n = 6)."""

    output = "point"

    def __init__(self, config: MINNConfig | None = None, seed: int | None = None):
        config = config if config is not None else MINNConfig()
        super().__init__(config)
        layers: list[nn.Module] = []
        width = config.n_features
        for _ in range(config.e_layers):
            layers += [nn.Linear(width, config.d_model), make_activation(config.activation)]
            width = config.d_model
        layers.append(nn.Linear(width, config.n_outputs))
        self.mlp = nn.Sequential(*layers)
        self.finish_init(seed)

    def predict(self, xp: Tensor) -> Tensor:
        """x' (B, L, 4n) -> W_t (B, 6) from the last row."""
        return self.mlp(xp[:, -1])


class RBFNetwork(BaselineModel):
    """Normalised Gaussian RBF network (868 parameters for 28 kernels, n = 6).

    ``phi_j = exp(-(||x - c_j|| e^{s_j})^2)``, normalised by ``sum_j phi_j + 1e-6``, then ``Linear(K -> 6, no bias)``.
    Centres start U(-1, 1) and log-shapes 0 (the authors' initialisation).
    """

    output = "point"

    def __init__(self, config: RBFConfig | None = None, seed: int | None = None):
        config = config if config is not None else RBFConfig()
        super().__init__(config)
        self.centers = nn.Parameter(torch.empty(config.n_kernels, config.n_features).uniform_(-1.0, 1.0))
        self.log_shapes = nn.Parameter(torch.zeros(config.n_kernels))
        self.linear = nn.Linear(config.n_kernels, config.n_outputs, bias=False)
        self.finish_init(seed)

    def reset_special_parameters(self, generator: torch.Generator | None) -> None:
        with torch.no_grad():
            self.centers.uniform_(-1.0, 1.0, generator=generator)
            self.log_shapes.zero_()

    def predict(self, xp: Tensor) -> Tensor:
        x = xp[:, -1]  # (B, 4n)
        dist = torch.cdist(x, self.centers)  # (B, K)
        phi = torch.exp(-(dist * self.log_shapes.exp()).square())
        phi = phi / (phi.sum(dim=-1, keepdim=True) + 1e-6)
        return self.linear(phi)
