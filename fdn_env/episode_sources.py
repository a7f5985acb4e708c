"""Open episodes from whatever a user points at: one file, a dataset directory, an authors' layout root, or objects.

:func:`open_episodes` returns a sequence-like object (``len``, ``[i]`` -> :class:`Episode`, ``names``) so that
the replay env and ``fdn dataset-stats`` read every supported source the same way.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Protocol, runtime_checkable

from estimator.episodes import EPISODE_SUFFIX, MANIFEST_NAME, Episode, load_dataset, load_episode
from fdn_env.authors_layout import AuthorsDataset, is_authors_layout

__all__ = ["EpisodeSource", "EpisodeList", "open_episodes"]


@runtime_checkable
class EpisodeSource(Protocol):
    """What :func:`open_episodes` returns."""

    def __len__(self) -> int: ...

    def __getitem__(self, index: int) -> Episode: ...

    @property
    def names(self) -> list[str]: ...


class EpisodeList:
    """In-memory episodes with the :class:`EpisodeSource` interface."""

    def __init__(self, episodes: Sequence[Episode]):
        if not episodes:
            raise ValueError("EpisodeList needs at least one episode")
        for i, episode in enumerate(episodes):
            if not isinstance(episode, Episode):
                raise TypeError(f"episodes[{i}] is a {type(episode).__name__}, not an Episode")
        self._episodes = list(episodes)

    def __len__(self) -> int:
        return len(self._episodes)

    def __getitem__(self, index: int) -> Episode:
        return self._episodes[index]

    def __iter__(self) -> Iterator[Episode]:
        return iter(self._episodes)

    @property
    def names(self) -> list[str]:
        """Episode names in order."""
        return [e.name for e in self._episodes]


def open_episodes(source: str | os.PathLike[str] | Episode | Sequence[Episode]) -> EpisodeSource:
    """Open ``source`` lazily where possible.

    Accepts an :class:`Episode` or a list of them, a ``*.episode.safetensors`` file, a dataset directory
    (``manifest.json`` or episode files) or an FDN authors' npy layout root (see :mod:`fdn_env.authors_layout`).

    Raises:
        FileNotFoundError: the path does not exist or holds no recognised episodes (the message names it).
    """
    if isinstance(source, Episode):
        return EpisodeList([source])
    if isinstance(source, Sequence) and not isinstance(source, (str, bytes)):
        return EpisodeList(list(source))
    path = Path(source)
    if path.is_file():
        if not path.name.endswith(EPISODE_SUFFIX):
            raise FileNotFoundError(f"{path}: not an episode file (expected the suffix {EPISODE_SUFFIX})")
        return EpisodeList([load_episode(path)])
    if path.is_dir():
        if (path / MANIFEST_NAME).is_file() or any(path.glob(f"*{EPISODE_SUFFIX}")):
            return load_dataset(path)
        if is_authors_layout(path):
            return AuthorsDataset(path)
        raise FileNotFoundError(
            f"{path}: no {MANIFEST_NAME}, no *{EPISODE_SUFFIX} files and not an FDN authors' npy layout"
        )
    raise FileNotFoundError(f"{path}: episode source does not exist")
