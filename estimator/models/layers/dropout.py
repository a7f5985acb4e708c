"""Fast dropout for CPU training: one 64-bit random draw gives the keep decisions of 2 (or 4) elements.

``torch.nn.functional.dropout`` on CPU spends most of its time in ``bernoulli_`` and boolean masking. Here each
element gets a uniformly random integer ``r`` of ``bits`` bits (32: two per 64-bit draw; 16: four) and the float
mask is built arithmetically: ``m = clamp((float(r) - t) s, 0, s)`` with ``s = 1 / (1 - p)`` and
``t = r_min + round(p 2^bits)`` (``r - t`` is integer-valued: <= 0 -> dropped, >= 1 -> kept with value s).
With 32 bits the drop probability is ``p`` to within ~1e-7 (float32 rounding of ``r`` next to ``t``; finer than
``torch.rand``'s 2^-24 grid); with 16 bits it is ``round(p 2^16) / 2^16`` (0.2 -> 0.1999969) and the scale is
``1 / (1 - that)``.
Uses (and advances) the default torch generator, so ``torch.manual_seed`` makes it reproducible.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["fast_dropout", "dropout_mask", "DEFAULT_RANDOM_BITS"]

#: Random bits per element used by :func:`fast_dropout` (32 = exact to ~1e-7; 16 = faster, p on a 2^-16 grid).
DEFAULT_RANDOM_BITS = 32

_VIEW = {32: torch.int32, 16: torch.int16}


def dropout_mask(shape: torch.Size | tuple[int, ...], p: float, device: torch.device | None = None,
                 bits: int = DEFAULT_RANDOM_BITS) -> Tensor:
    """float32 mask of ``shape``: 0 with probability ``p``, else ``1 / (1 - p)`` (see the module docstring)."""
    if not 0.0 < p < 0.99:
        raise ValueError(f"dropout_mask: p must be in (0, 0.99), got {p}")
    if bits not in _VIEW:
        raise ValueError(f"dropout_mask: bits must be 32 or 16, got {bits}")
    n = 1
    for s in shape:
        n *= int(s)
    per_draw = 64 // bits
    draws = torch.empty((n + per_draw - 1) // per_draw, dtype=torch.int64, device=device).random_(-(2**63), None)
    r = draws.view(_VIEW[bits])[:n].view(shape)
    k = round(p * 2**bits)
    scale = 1.0 / (1.0 - k / 2**bits)
    return r.float().sub_(float(-(2 ** (bits - 1)) + k)).mul_(scale).clamp_(0.0, scale)


def fast_dropout(x: Tensor, p: float, training: bool, bits: int | None = None) -> Tensor:
    """Dropout of ``x`` with probability ``p`` (identity when not training or ``p == 0``)."""
    if not training or p == 0.0:
        return x
    if x.device.type != "cpu" or p >= 0.99:
        return F.dropout(x, p, True)
    return x * dropout_mask(x.shape, p, x.device, DEFAULT_RANDOM_BITS if bits is None else bits)
