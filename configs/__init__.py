"""YAML configuration files shipped as package data.

Configs are grouped by area: ``env/`` (Gymnasium envs), ``estimator/`` (FDN, baselines, training profiles).
Use :func:`load_yaml` to read one by its relative path, e.g. ``load_yaml("estimator/fdn.yaml")``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import yaml

__all__ = ["load_yaml", "config_path", "available"]


def config_path(relative: str) -> Path:
    """Absolute path of a shipped config, e.g. ``config_path("env/grinding.yaml")``."""
    path = Path(str(resources.files(__package__).joinpath(relative)))
    if not path.is_file():
        raise FileNotFoundError(f"no shipped config {relative!r}; available: {', '.join(available()) or 'none'}")
    return path


def available() -> list[str]:
    """Relative paths of every shipped YAML config."""
    root = Path(str(resources.files(__package__)))
    return sorted(str(p.relative_to(root)) for p in root.rglob("*.yaml"))


def load_yaml(path_or_relative: str | Path) -> dict[str, Any]:
    """Load a YAML mapping from a file path or a shipped config's relative path.

    Raises ``ValueError`` naming the file when the document is not a mapping.
    """
    path = Path(path_or_relative)
    if not path.is_file():
        path = config_path(str(path_or_relative))
    with path.open("r", encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a YAML mapping at the top level, got {type(data).__name__}")
    return data
