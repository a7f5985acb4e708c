"""The wrench-source protocol as ``policies`` uses it: :class:`WrenchEstimate` and the stream-selection helper.

``estimator.sources`` (contract §1) is the owner of the protocol; this module re-exports its ``WrenchEstimate``,
``make_source``, ``register_source`` and ``stream_mask`` so the rest of ``policies`` has one import point.
"""

from __future__ import annotations

from estimator.sources import WrenchEstimate, make_source, register_source, stream_mask

__all__ = ["WrenchEstimate", "make_source", "register_source", "stream_mask"]
