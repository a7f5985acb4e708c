"""The wrench-source protocol as ``policies`` uses it: :class:`WrenchEstimate` and the stream-selection helper.

``estimator.sources`` (contract §1) is the owner of the protocol; this module re-exports its ``WrenchEstimate`` and
``register_source`` so the rest of ``policies`` has one import point.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from estimator.sources import WrenchEstimate, make_source, register_source

__all__ = ["WrenchEstimate", "make_source", "register_source", "stream_mask"]


def stream_mask(stream_ids: Any, n_streams: int) -> np.ndarray:
    """(S,) bool mask of ``stream_ids`` (None = all; an int, indices, or an (S,) bool mask)."""
    mask = np.zeros(n_streams, dtype=bool)
    if stream_ids is None:
        mask[:] = True
        return mask
    sel = np.asarray(stream_ids)
    if sel.dtype == bool:
        if sel.shape != (n_streams,):
            raise ValueError(f"stream mask must have shape ({n_streams},), got {sel.shape}")
        return sel.copy()
    idx = np.atleast_1d(sel).astype(np.int64)
    if idx.size and (idx.min() < -n_streams or idx.max() >= n_streams):
        raise IndexError(f"stream index out of range for {n_streams} streams: {idx}")
    mask[idx] = True
    return mask
