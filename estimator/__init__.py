"""Learned wrench estimation: episode records, signal pipeline, FDN and baselines, training, metrics, online inference.

This package never imports Gymnasium or MuJoCo: it consumes episode records (``estimator.episodes``) that the
simulator or a recording converter writes.
"""

from estimator._version import __version__

__all__ = ["__version__"]
