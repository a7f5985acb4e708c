"""The FDN authors' parameter initialisation (digest §1.9), applied by default in ``FDN.__init__``.

For every parameter with at least 2 elements: LayerNorm weights -> 1; FEF kernels -> softplus^-1(1) + 0.01 N(0, 1)
(unit gain with small jitter); all biases -> 0; every other weight (Linear, Conv, gate, attention, heads)
-> N(0, 0.01^2). One-element parameters are left as constructed.
"""

from __future__ import annotations

import torch
from torch import nn

from estimator.models.layers.fef import SOFTPLUS_INV_ONE, FrequencyEnhancementFilter

__all__ = ["initialize_params", "WEIGHT_STD", "FEF_KERNEL_STD"]

WEIGHT_STD = 0.01
FEF_KERNEL_STD = 0.01


@torch.no_grad()
def initialize_params(model: nn.Module, generator: torch.Generator | None = None) -> nn.Module:
    """Re-initialise ``model`` in place with the authors' scheme; returns it. ``generator`` seeds the draws."""
    for module in model.modules():
        for name, param in module.named_parameters(recurse=False):
            if param.numel() < 2:
                continue
            if isinstance(module, nn.LayerNorm):
                param.fill_(1.0 if name == "weight" else 0.0)
            elif isinstance(module, FrequencyEnhancementFilter) and name == "kernel_weight":
                param.normal_(0.0, FEF_KERNEL_STD, generator=generator).add_(SOFTPLUS_INV_ONE)
            elif name.endswith("bias"):
                param.zero_()
            else:
                param.normal_(0.0, WEIGHT_STD, generator=generator)
    return model
