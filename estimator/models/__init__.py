"""Wrench estimation models (FDN and baselines).

``FDNConfig`` (frozen hyperparameters + ablation switches), ``FDN`` (the model), ``FDNOutput`` (its forecast),
``FastFDN`` (inference snapshot), ``count_parameters`` and ``describe``.
"""

from estimator.models.fast import FastFDN
from estimator.models.fdn import FDN, FDNOutput, count_parameters, describe
from estimator.models.fdn_config import ABLATIONS, MODALITIES, FDNConfig

__all__ = ["FDN", "FDNConfig", "FDNOutput", "FastFDN", "ABLATIONS", "MODALITIES", "count_parameters", "describe"]
