"""Shipped estimator checkpoints (package data) and the names that resolve to them.

``estimator/weights/default/`` is the project's default FDN checkpoint (``checkpoint.json`` + ``model.safetensors``,
written by ``fdn train``; see the README for the command that reproduces it). ``estimator/weights/previous/`` is
the default of the physics before the drum-pose fix (``SimConfig.drum_position="previous"``; the README's figures
measured on that physics name it with ``--checkpoint previous``), kept so that they stay reproducible.
``resolve_checkpoint("default")`` (or ``"previous"``) returns that directory; any other value is returned as a path
unchanged. :class:`estimator.sources.FDNSource` and ``estimator.load`` resolve names through here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_CHECKPOINT_DIR", "CHECKPOINT_NAMES", "load", "resolve_checkpoint"]

#: the package-data directory of the shipped default FDN checkpoint
DEFAULT_CHECKPOINT_DIR = Path(__file__).resolve().parent / "default"

#: names accepted in place of a checkpoint path
CHECKPOINT_NAMES: dict[str, Path] = {"default": DEFAULT_CHECKPOINT_DIR,
                                     "previous": DEFAULT_CHECKPOINT_DIR.with_name("previous")}


def resolve_checkpoint(path: str | os.PathLike[str]) -> Path:
    """A checkpoint name (``"default"``) or path -> the checkpoint directory path.

    Raises:
        FileNotFoundError: a name was given but its package-data directory holds no ``checkpoint.json``.
    """
    if isinstance(path, str) and path in CHECKPOINT_NAMES:
        directory = CHECKPOINT_NAMES[path]
        if not (directory / "checkpoint.json").is_file():
            raise FileNotFoundError(
                f"the shipped {path!r} checkpoint is not installed ({directory}/checkpoint.json is missing); "
                "pass a checkpoint directory written by `fdn train` instead"
            )
        return directory
    return Path(path)


def load(path: str | os.PathLike[str], **kwargs: Any) -> Any:
    """``estimator.load``: open a checkpoint directory or name (``"default"``) as a ``Forecaster``."""
    from estimator.forecaster import load as load_forecaster

    return load_forecaster(resolve_checkpoint(path), **kwargs)
