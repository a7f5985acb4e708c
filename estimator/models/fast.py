"""Inference snapshot of an FDN: cached fused weights, no sampling, no autograd.

``FastFDN(model)(x, channel_mask=None) -> (trend, mu, logvar)``, each (B, T, 6), equal to the eval-mode
``model(x, channel_mask, sample=False)`` to 1e-5. Later changes to ``model`` are not seen (call
``model.fast_forecaster()`` again). ``compile=True`` additionally runs the forward through ``torch.compile``
(a C++ compiler is needed; the first call per input shape compiles for seconds; falls back to eager on failure).
"""

from __future__ import annotations

import copy
import warnings

import torch
from torch import Tensor, nn

from estimator.models.fused import fused_forward, fused_weights

__all__ = ["FastFDN"]


class FastFDN(nn.Module):
    """Frozen, eval-only fast path of an :class:`~estimator.models.fdn.FDN` (see module docstring)."""

    def __init__(self, model: nn.Module, compile: bool = False):
        super().__init__()
        self.config = model.config
        self._model = copy.deepcopy(model).eval().requires_grad_(False)  # for masks, filters and validation
        with torch.no_grad():
            self.weights = fused_weights(self._model).detached()
        self._compiled = torch.compile(self._run, dynamic=False) if compile else None
        self.eval()

    def _run(self, x: Tensor, mask: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
        cfg = self.config
        trend, mu, logvar = fused_forward(cfg, self.weights, x, mask, training=False)
        filt = self._model.fpf_residual
        if cfg.filter_residual_variance and cfg.residual_head and filt is not None:
            logvar = filt.filter_variance(logvar.exp()).log()
        return trend, mu, logvar

    def forward(self, x: Tensor, channel_mask: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """(B, L, 5n) histories -> (trend, mu, logvar), each (B, T, 6), normalised units."""
        m = self._model
        m._check_input(x)
        mask = m.effective_mask(channel_mask, x.shape[0], x.device)
        x = x.float()
        if self._compiled is not None:
            try:
                with torch.no_grad():
                    return self._compiled(x, mask)
            except Exception as exc:  # noqa: BLE001 - any compiler failure: fall back to eager, once
                warnings.warn(f"FastFDN: torch.compile failed ({type(exc).__name__}: {exc}); using eager",
                              RuntimeWarning, stacklevel=2)
                self._compiled = None
        with torch.inference_mode():
            return self._run(x, mask)

    def train(self, mode: bool = True) -> FastFDN:
        """FastFDN is eval-only; ``train(True)`` is refused."""
        if mode:
            raise RuntimeError("FastFDN is an inference snapshot; train the FDN model instead")
        return super().train(False)
