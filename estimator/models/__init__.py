"""Wrench estimation models (FDN and baselines)."""
