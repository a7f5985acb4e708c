"""Learned wrench estimation: episode records, signal pipeline, FDN and baselines, training, metrics, online inference.

This package never imports Gymnasium or MuJoCo: it consumes episode records (``estimator.episodes``) that the
simulator or a recording converter writes. ``estimator.load(path)`` opens a trained checkpoint as a forecaster;
it is imported lazily so that ``import estimator`` (and ``import fdn_env``) does not pull in torch.
"""

from __future__ import annotations

from typing import Any

from estimator._version import __version__

__all__ = ["__version__", "load"]


def __getattr__(name: str) -> Any:
    if name == "load":  # resolves names such as "default" (estimator.weights) before estimator.forecaster.load
        from estimator.weights import load

        return load
    raise AttributeError(f"module 'estimator' has no attribute {name!r}")
