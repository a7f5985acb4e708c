"""Training data for FDN: normalisation statistics, windows, decomposition targets, episode split.

The data transformation half of the GluonTS-style split (network in :mod:`estimator.models`, training
loop in :mod:`estimator.train`). Everything here works on *prepared* episodes, i.e. the physical-unit
arrays returned by :func:`estimator.signal.prepare_episode`:

- ``x`` (N, 5n) model inputs ``[dq, qdot, qddot, u, q0]`` (rad, rad/s, rad/s^2, Pa, rad),
- ``wrench`` (N, 6) processed base-frame wrench ``fx fy fz mx my mz`` (N, Nm).

Windows follow the authors' indexing (digest §4.5): for a start ``s`` the input holds rows
``[s, s+L)`` and the target rows ``[s+L, s+L+T)``, for every ``s`` in ``[0, N-L-T]`` (strided).
Targets are z-scored with the training statistics and decomposed *per window* into a 1 Hz trend and
its exact complement, the residual (digest §4.6).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from estimator.episodes import DEFAULT_U_KIND

__all__ = [
    "NormStats",
    "EpisodeArrays",
    "DEFAULT_U_KIND",
    "common_u_kind",
    "checkpoint_u_kind",
    "EpisodeSplit",
    "WindowBatch",
    "WindowDataset",
    "WindowLoader",
    "compute_norm_stats",
    "decompose_targets",
    "default_split",
    "split_episodes",
    "prepare_dataset",
    "select",
]

N_WRENCH = 6


# ----------------------------------------------------------------------------------------------
# Prepared episodes
# ----------------------------------------------------------------------------------------------


def common_u_kind(episodes: Sequence[EpisodeArrays], where: str) -> str:
    """The one ``u_kind`` of ``episodes``; a ValueError naming the episodes when they mix (Δp with load pressure
    would train one map on two different signals)."""
    kinds: dict[str, list[str]] = {}
    for e in episodes:
        kinds.setdefault(e.u_kind, []).append(e.name)
    if len(kinds) > 1:
        detail = "; ".join(f"{k}: {v}" for k, v in sorted(kinds.items()))
        raise ValueError(f"{where}: the episodes' actuation signals differ (u_kind) — {detail}")
    return next(iter(kinds), DEFAULT_U_KIND)


def checkpoint_u_kind(meta: dict) -> str:
    """The ``u_kind`` a checkpoint was trained on (its train state; checkpoints written before it was recorded were
    trained on differential pressure)."""
    return str(meta.get("train_state", {}).get("u_kind") or DEFAULT_U_KIND)


@dataclass
class EpisodeArrays:
    """One episode in model-ready physical units.

    Attributes:
        name: episode name (from the dataset manifest).
        session: session label, e.g. ``"soft"`` or ``"stiff"``.
        x: (N, 5n) inputs ``[dq, qdot, qddot, u, q0]`` in physical units.
        wrench: (N, 6) processed base-frame wrench (N, Nm).
        u_offset: (n,) actuation offset the preprocessing subtracted (give it to an online estimator to
            reproduce ``x``), or None.
        u_kind: what ``u`` is (the episode metadata's ``u_kind``; :data:`DEFAULT_U_KIND` when it says nothing).
    """

    name: str
    session: str
    x: np.ndarray
    wrench: np.ndarray
    u_offset: np.ndarray | None = None
    u_kind: str = DEFAULT_U_KIND

    def __post_init__(self) -> None:
        if self.x.ndim != 2 or self.x.shape[1] % 5 != 0:
            raise ValueError(f"episode {self.name!r}: x must be (N, 5n), got shape {self.x.shape}")
        if self.wrench.shape != (self.x.shape[0], N_WRENCH):
            raise ValueError(
                f"episode {self.name!r}: wrench must be ({self.x.shape[0]}, 6), got {self.wrench.shape}"
            )

    @property
    def n_samples(self) -> int:
        return int(self.x.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.x.shape[1] // 5)

    @property
    def max_abs_force(self) -> float:
        """Largest |f_i| over the three force channels (N), as Table I's max|f|."""
        return float(np.max(np.abs(self.wrench[:, :3]))) if self.n_samples else 0.0


def prepare_dataset(dataset, names: Sequence[str] | None = None) -> list[EpisodeArrays]:
    """Run the episode pipeline (:func:`estimator.signal.preprocess_episode`) on an ``EpisodeDataset``.

    Args:
        dataset: a lazy ``EpisodeDataset`` (``len``, ``[i]`` -> Episode, ``.manifest``).
        names: optional subset of episode names to prepare (manifest order is kept).

    Returns:
        list of :class:`EpisodeArrays` in manifest order.
    """
    from estimator.signal import preprocess_episode

    manifest = list(dataset.manifest)
    known = [str(m["name"]) for m in manifest]
    if names is not None:
        missing = sorted(set(names) - set(known))
        if missing:
            raise KeyError(f"episodes {missing} not in the dataset manifest (known: {known})")
    out = []
    for i, entry in enumerate(manifest):
        name = str(entry["name"])
        if names is not None and name not in names:
            continue
        episode = dataset[i]
        prepared = preprocess_episode(episode)
        session = str(entry.get("session", episode.metadata.get("session", "")))
        u_kind = str(episode.metadata.get("u_kind") or DEFAULT_U_KIND)
        out.append(EpisodeArrays(name, session, prepared.x, prepared.wrench, prepared.u_offset, u_kind))
    return out


# ----------------------------------------------------------------------------------------------
# Normalisation statistics
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NormStats:
    """Per-channel z-score statistics, computed from training episodes only (digest §4.7).

    Attributes:
        mean_i, std_i: (5n,) input mean and std in physical units.
        mean_o, std_o: (6,) wrench mean and std (N, Nm).
    """

    mean_i: np.ndarray
    std_i: np.ndarray
    mean_o: np.ndarray
    std_o: np.ndarray

    def __post_init__(self) -> None:
        for field in ("mean_i", "std_i", "mean_o", "std_o"):
            value = np.asarray(getattr(self, field), dtype=np.float32)
            if value.ndim != 1 or not np.all(np.isfinite(value)):
                raise ValueError(f"NormStats.{field} must be a finite 1-D array, got {value!r}")
            object.__setattr__(self, field, value)
        if self.mean_i.shape != self.std_i.shape or self.mean_i.shape[0] % 5:
            raise ValueError(f"NormStats: mean_i/std_i must be (5n,), got {self.mean_i.shape}/{self.std_i.shape}")
        if self.mean_o.shape != (N_WRENCH,) or self.std_o.shape != (N_WRENCH,):
            raise ValueError(f"NormStats: mean_o/std_o must be (6,), got {self.mean_o.shape}/{self.std_o.shape}")
        if np.any(self.std_i <= 0) or np.any(self.std_o <= 0):
            raise ValueError("NormStats: std_i and std_o must be > 0")

    @property
    def n_joints(self) -> int:
        return int(self.mean_i.shape[0] // 5)

    def normalize_inputs(self, x):
        """(..., 5n) physical -> z-scored (numpy or torch, dtype kept)."""
        return (x - _like(self.mean_i, x)) / _like(self.std_i, x)

    def normalize_outputs(self, y):
        """(..., 6) physical wrench -> z-scored."""
        return (y - _like(self.mean_o, y)) / _like(self.std_o, y)

    def denormalize_outputs(self, y):
        """(..., 6) z-scored wrench -> physical (N, Nm)."""
        return y * _like(self.std_o, y) + _like(self.mean_o, y)

    def to_dict(self) -> dict:
        """JSON-serialisable form (lists of float)."""
        return {k: [float(v) for v in getattr(self, k)] for k in ("mean_i", "std_i", "mean_o", "std_o")}

    @classmethod
    def from_dict(cls, data: dict) -> NormStats:
        missing = [k for k in ("mean_i", "std_i", "mean_o", "std_o") if k not in data]
        if missing:
            raise KeyError(f"NormStats: missing keys {missing}")
        return cls(**{k: np.asarray(data[k], dtype=np.float32) for k in ("mean_i", "std_i", "mean_o", "std_o")})


def _like(stat: np.ndarray, ref):
    if isinstance(ref, torch.Tensor):
        return torch.as_tensor(stat, dtype=ref.dtype, device=ref.device)
    return stat.astype(np.asarray(ref).dtype if np.asarray(ref).dtype.kind == "f" else np.float64)


class _RunningMoments:
    """Chan/Welford merge of per-chunk moments in float64 (count, mean, M2 per channel)."""

    def __init__(self, n_channels: int) -> None:
        self.count = np.zeros(n_channels, dtype=np.float64)
        self.mean = np.zeros(n_channels, dtype=np.float64)
        self.m2 = np.zeros(n_channels, dtype=np.float64)

    def update(self, x: np.ndarray, channels: np.ndarray | None = None) -> None:
        """Merge the rows of ``x`` (N, C); ``channels`` (C,) bool selects which channels count."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape[0] == 0:
            return
        use = np.ones(x.shape[1], dtype=bool) if channels is None else channels
        n_b = float(x.shape[0])
        mean_b = x.mean(axis=0)
        m2_b = ((x - mean_b) ** 2).sum(axis=0)
        n_a = self.count
        n = n_a + n_b
        delta = mean_b - self.mean
        new_mean = self.mean + delta * n_b / n
        new_m2 = self.m2 + m2_b + delta**2 * n_a * n_b / n
        self.count = np.where(use, n, self.count)
        self.mean = np.where(use, new_mean, self.mean)
        self.m2 = np.where(use, new_m2, self.m2)

    def std(self, min_std: float) -> tuple[np.ndarray, np.ndarray]:
        """(mean, unbiased std clamped below at ``min_std``); channels never seen get (0, 1)."""
        var = np.where(self.count > 1, self.m2 / np.maximum(self.count - 1, 1), 0.0)
        std = np.maximum(np.sqrt(np.maximum(var, 0.0)), min_std)
        seen = self.count > 0
        return np.where(seen, self.mean, 0.0), np.where(seen, std, 1.0)


def compute_norm_stats(
    episodes: Iterable[EpisodeArrays | tuple[np.ndarray, np.ndarray]],
    min_std: float = 1e-6,
    q0_min_std: float | None = None,
) -> NormStats:
    """Per-channel mean and unbiased std over TRAINING episodes, streamed in float64.

    - Time-varying inputs (dq, qdot, qddot, u) and the wrench: pooled over every sample of every
      episode; ``u`` channels that are identically zero in an episode (no actuation recorded) are
      left out for that episode, as the authors did.
    - ``q0`` channels: mean and unbiased std across the episodes' initial poses (one value per episode).
    - ``std = max(sqrt(var), min_std)``; ``min_std = 1e-6`` reproduces the authors' ``clamp_min(var, 1e-12)``.

    Args:
        episodes: prepared training episodes (or ``(x, wrench)`` tuples), physical units.
        min_std: lower bound on every std (same unit as its channel).
        q0_min_std: lower bound for the q0 channels (rad); defaults to ``min_std``. With few training
            episodes the spread of initial poses can be tiny, so a larger floor avoids huge z-scores.

    Returns:
        :class:`NormStats` (float32).
    """
    inputs: _RunningMoments | None = None
    outputs = _RunningMoments(N_WRENCH)
    q0_rows: list[np.ndarray] = []
    n_channels = None
    for i, item in enumerate(episodes):
        x, wrench = (item.x, item.wrench) if isinstance(item, EpisodeArrays) else item
        x = np.asarray(x)
        wrench = np.asarray(wrench)
        if n_channels is None:
            n_channels = x.shape[1]
            if n_channels % 5:
                raise ValueError(f"episode {i}: x must be (N, 5n), got {x.shape}")
            inputs = _RunningMoments(4 * (n_channels // 5))
        elif x.shape[1] != n_channels:
            raise ValueError(f"episode {i}: x has {x.shape[1]} channels, earlier episodes {n_channels}")
        if x.shape[0] == 0:
            continue
        n = n_channels // 5
        dynamic = x[:, : 4 * n]
        use = np.ones(4 * n, dtype=bool)
        use[3 * n : 4 * n] = np.any(dynamic[:, 3 * n : 4 * n] != 0, axis=0)
        inputs.update(dynamic, use)
        outputs.update(wrench)
        q0_rows.append(np.asarray(x[0, 4 * n :], dtype=np.float64))
    if inputs is None or not q0_rows:
        raise ValueError("compute_norm_stats: no (non-empty) training episodes given")
    mean_dyn, std_dyn = inputs.std(min_std)
    mean_o, std_o = outputs.std(min_std)
    q0 = np.stack(q0_rows)
    q0_mean = q0.mean(axis=0)
    q0_var = q0.var(axis=0, ddof=1) if q0.shape[0] > 1 else np.zeros(q0.shape[1])
    q0_std = np.maximum(np.sqrt(q0_var), min_std if q0_min_std is None else q0_min_std)
    return NormStats(
        mean_i=np.concatenate([mean_dyn, q0_mean]),
        std_i=np.concatenate([std_dyn, q0_std]),
        mean_o=mean_o,
        std_o=std_o,
    )


# ----------------------------------------------------------------------------------------------
# Decomposition targets
# ----------------------------------------------------------------------------------------------


def decompose_targets(
    y: torch.Tensor, cutoff_hz: float = 1.0, fs_hz: float = 100.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-window trend/residual split of normalised targets (digest §4.6).

    Args:
        y: (B, T, 6) z-scored wrench windows.
    Returns:
        (trend, residual), each (B, T, 6); ``trend + residual == y``.
    """
    try:
        from estimator import signal_torch
    except ImportError:  # the numpy pipeline has the same response function
        from estimator.signal import lowpass

        trend = torch.as_tensor(
            np.asarray(lowpass(y.detach().cpu().numpy(), cutoff_hz, fs_hz, axis=1)), dtype=y.dtype
        )
        return trend, y - trend
    return signal_torch.decompose(y, cutoff_hz, fs_hz)


# ----------------------------------------------------------------------------------------------
# Windows
# ----------------------------------------------------------------------------------------------


@dataclass
class WindowBatch:
    """A batch of windows (normalised units).

    Attributes:
        x: (B, L, 5n) inputs.  y: (B, T, 6) targets.
        y_trend, y_res: (B, T, 6) per-window 1 Hz decomposition of ``y`` (None if not requested).
        episode: (B,) episode index into the dataset's episode list.  start: (B,) window start row.
        y_now: (B, 6) wrench at the last input row ``s + L - 1`` (the target W_t of point and
            sequence-to-point estimators).
    """

    x: torch.Tensor
    y: torch.Tensor
    y_trend: torch.Tensor | None
    y_res: torch.Tensor | None
    episode: np.ndarray
    start: np.ndarray
    y_now: torch.Tensor | None = None

    def __len__(self) -> int:
        return int(self.x.shape[0])


class WindowDataset(torch.utils.data.Dataset):
    """Sliding windows over prepared episodes, normalised with training statistics.

    Window ``i`` of episode ``e`` with start ``s``: input rows ``[s, s+L)``, target rows
    ``[s+L, s+L+T)``, ``s`` in ``range(0, N-L-T+1, stride)``. Episodes shorter than ``L+T`` give no
    windows (they are counted in :attr:`skipped_episodes`).

    Args:
        episodes: prepared episodes (physical units).
        stats: normalisation statistics (from the training episodes).
        seq_len: L, history length in samples.  pred_len: T, horizon in samples.
        stride: step between consecutive window starts (1 for evaluation).
    """

    def __init__(
        self,
        episodes: Sequence[EpisodeArrays],
        stats: NormStats,
        seq_len: int = 100,
        pred_len: int = 100,
        stride: int = 1,
    ) -> None:
        if seq_len < 1 or pred_len < 1 or stride < 1:
            raise ValueError(
                f"WindowDataset: seq_len, pred_len, stride must be >= 1, got {seq_len}, {pred_len}, {stride}"
            )
        self.episodes = list(episodes)
        self.stats = stats
        self.seq_len = int(seq_len)
        self.pred_len = int(pred_len)
        self.stride = int(stride)
        xs, ys, ep_idx, starts, offsets = [], [], [], [], []
        offset = 0
        self.skipped_episodes: list[str] = []
        for e, ep in enumerate(self.episodes):
            if ep.x.shape[1] != stats.mean_i.shape[0]:
                raise ValueError(
                    f"episode {ep.name!r}: x has {ep.x.shape[1]} channels, stats expect {stats.mean_i.shape[0]}"
                )
            xs.append(stats.normalize_inputs(np.asarray(ep.x, dtype=np.float64)).astype(np.float32))
            ys.append(stats.normalize_outputs(np.asarray(ep.wrench, dtype=np.float64)).astype(np.float32))
            n_valid = ep.n_samples - self.seq_len - self.pred_len + 1
            if n_valid <= 0:
                self.skipped_episodes.append(ep.name)
            s = np.arange(0, max(n_valid, 0), self.stride, dtype=np.int64)
            ep_idx.append(np.full(s.shape, e, dtype=np.int64))
            starts.append(s)
            offsets.append(offset)
            offset += ep.n_samples
        n_ch = stats.mean_i.shape[0]
        self._x = torch.from_numpy(np.concatenate(xs) if xs else np.zeros((0, n_ch), np.float32))
        self._y = torch.from_numpy(np.concatenate(ys) if ys else np.zeros((0, N_WRENCH), np.float32))
        self.episode_index = np.concatenate(ep_idx) if ep_idx else np.zeros(0, np.int64)
        self.start = np.concatenate(starts) if starts else np.zeros(0, np.int64)
        self._offset = np.asarray(offsets, dtype=np.int64)
        self._ar_in = torch.arange(self.seq_len)
        self._ar_out = torch.arange(self.seq_len, self.seq_len + self.pred_len)

    def __len__(self) -> int:
        return int(self.start.shape[0])

    def windows_per_episode(self) -> list[int]:
        """Number of windows of every episode (same order as ``episodes``)."""
        return np.bincount(self.episode_index, minlength=len(self.episodes)).tolist()

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Window ``i`` -> ``(x (L, 5n), y (T, 6))`` normalised float32."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"window index {i} out of range for {len(self)} windows")
        batch = self.batch(np.asarray([i % len(self)]), decompose=False)
        return batch.x[0], batch.y[0]

    def batch(self, indices: np.ndarray, decompose: bool = True) -> WindowBatch:
        """Gather windows ``indices`` (B,) in one vectorised copy; optionally add the 1 Hz decomposition."""
        indices = np.asarray(indices, dtype=np.int64)
        ep = self.episode_index[indices]
        base = torch.from_numpy(self._offset[ep] + self.start[indices])[:, None]
        x = self._x[base + self._ar_in]
        y = self._y[base + self._ar_out]
        trend = res = None
        if decompose:
            trend, res = decompose_targets(y)
        y_now = self._y[base[:, 0] + (self.seq_len - 1)]
        return WindowBatch(x, y, trend, res, ep, self.start[indices].copy(), y_now)


class WindowLoader:
    """Deterministic batch iterator over a :class:`WindowDataset` that counts what it returns.

    Args:
        dataset: the windows.
        batch_size: windows per batch.
        shuffle: permute windows every epoch (permutation seeded by ``(seed, epoch)``).
        seed: seed of the permutation.
        drop_last: drop the last incomplete batch (training only; evaluation never drops).
        decompose: attach the per-window 1 Hz trend/residual targets.
    """

    def __init__(
        self,
        dataset: WindowDataset,
        batch_size: int = 64,
        shuffle: bool = False,
        seed: int = 0,
        drop_last: bool = False,
        decompose: bool = True,
    ) -> None:
        if batch_size < 1:
            raise ValueError(f"WindowLoader: batch_size must be >= 1, got {batch_size}")
        self.dataset = dataset
        self.batch_size = int(batch_size)
        self.shuffle = shuffle
        self.seed = int(seed)
        self.drop_last = drop_last
        self.decompose = decompose
        self.epoch = 0
        self.samples_returned = 0

    def set_epoch(self, epoch: int) -> None:
        """Select the permutation of ``epoch`` (0-based)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        n = len(self.dataset)
        return n // self.batch_size if self.drop_last else -(-n // self.batch_size)

    @property
    def n_samples(self) -> int:
        """Windows one full pass returns."""
        return len(self) * self.batch_size if self.drop_last else len(self.dataset)

    def __iter__(self) -> Iterator[WindowBatch]:
        n = len(self.dataset)
        if self.shuffle:
            order = np.random.default_rng([self.seed, self.epoch]).permutation(n)
        else:
            order = np.arange(n)
        self.samples_returned = 0
        for b in range(len(self)):
            idx = order[b * self.batch_size : (b + 1) * self.batch_size]
            batch = self.dataset.batch(idx, decompose=self.decompose)
            self.samples_returned += len(batch)
            yield batch
        if not self.drop_last and self.samples_returned != n:  # pragma: no cover - invariant
            raise RuntimeError(f"WindowLoader returned {self.samples_returned} of {n} windows")


# ----------------------------------------------------------------------------------------------
# Train/test split by episode
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeSplit:
    """Episode names of the training and test sets (disjoint) and how they were chosen."""

    train: tuple[str, ...]
    test: tuple[str, ...]
    rule: str = "explicit"

    def to_dict(self) -> dict:
        return {"train": list(self.train), "test": list(self.test), "rule": self.rule}


@dataclass(frozen=True)
class _Info:
    name: str
    session: str
    n_samples: int
    max_abs_force: float


def default_split(episodes: Sequence[EpisodeArrays], n_test_per_session: int = 2) -> EpisodeSplit:
    """The paper's test-set rule mapped onto the simulated sessions (paper §IV-A).

    The paper holds out two episodes per session: from 'Soft' the longest and the shortest, from
    'Stiff' the one with outlier wrench magnitudes and the longest. Here:

    - ``stiff``: the most extreme (largest max |f|) and the longest of the rest;
    - ``soft``: the longest and the shortest of the rest;
    - if the most extreme episode overall is soft and not yet held out, it replaces the shortest soft one;
    - any other session: its longest and the shortest;
    - a session never gives away all its episodes (at least one stays for training).
    Ties break by manifest order.

    Args:
        episodes: all prepared episodes of the dataset.
        n_test_per_session: test episodes per session (paper: 2).
    """
    infos = [_Info(e.name, e.session, e.n_samples, e.max_abs_force) for e in episodes]
    if len({i.name for i in infos}) != len(infos):
        raise ValueError("default_split: episode names are not unique")
    sessions: dict[str, list[_Info]] = {}
    for info in infos:
        sessions.setdefault(info.session, []).append(info)
    test: list[str] = []
    for session, members in sessions.items():
        k = min(n_test_per_session, len(members) - 1)
        if session == "stiff":
            rules = [(lambda i: i.max_abs_force, True), (lambda i: i.n_samples, True)]
        else:
            rules = [(lambda i: i.n_samples, True), (lambda i: i.n_samples, False)]
        rules += [(lambda i: i.n_samples, True)] * max(0, k - len(rules))
        rest = list(members)
        for key, reverse in rules[:k]:
            pick = sorted(rest, key=key, reverse=reverse)[0]  # sorted() is stable: ties keep manifest order
            rest.remove(pick)
            test.append(pick.name)
    extreme = max(infos, key=lambda i: i.max_abs_force, default=None)
    soft = sessions.get("soft", [])
    if extreme is not None and extreme.name not in test and extreme.session == "soft" and len(soft) > 1:
        soft_test = [i for i in soft if i.name in test]
        if len(soft_test) >= 2:  # keep the longest, swap the shortest for the extreme one
            shortest = min(soft_test, key=lambda i: i.n_samples)
            test[test.index(shortest.name)] = extreme.name
    train = [i.name for i in infos if i.name not in test]
    if not train:
        raise ValueError("default_split: no episode left for training")
    order = {i.name: k for k, i in enumerate(infos)}
    return EpisodeSplit(
        tuple(train), tuple(sorted(test, key=order.__getitem__)), rule="paper (2 per session: soft longest+shortest, "
        "stiff most extreme+longest)"
    )


def split_episodes(
    episodes: Sequence[EpisodeArrays],
    test: Sequence[str] | None = None,
    train: Sequence[str] | None = None,
) -> EpisodeSplit:
    """Split by episode: explicit lists, or :func:`default_split` when ``test`` is None.

    Args:
        episodes: all prepared episodes.
        test: test episode names; None -> default paper rule.
        train: training episode names; None -> every episode not in ``test``.
    """
    names = [e.name for e in episodes]
    if test is None and train is None:
        return default_split(episodes)
    known = set(names)
    for label, group in (("test", test), ("train", train)):
        unknown = sorted(set(group or ()) - known)
        if unknown:
            raise KeyError(f"split: {label} episodes {unknown} are not in the dataset (known: {names})")
    if test is None:
        test = [n for n in names if n not in set(train)]
    if train is None:
        train = [n for n in names if n not in set(test)]
    overlap = sorted(set(train) & set(test))
    if overlap:
        raise ValueError(f"split: episodes {overlap} are in both train and test")
    if not train:
        raise ValueError("split: the training set is empty")
    return EpisodeSplit(tuple(train), tuple(test), rule="explicit")


def select(episodes: Sequence[EpisodeArrays], names: Sequence[str]) -> list[EpisodeArrays]:
    """The episodes named in ``names``, in that order."""
    by_name = {e.name: e for e in episodes}
    return [by_name[n] for n in names]


def replace_stats(stats: NormStats, **changes: np.ndarray) -> NormStats:
    """Copy of ``stats`` with some arrays replaced (e.g. pretraining statistics)."""
    return dataclasses.replace(stats, **changes)
