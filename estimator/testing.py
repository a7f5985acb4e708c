"""Synthetic episode records for tests, benchmarks and examples (no simulator needed).

The signals are smooth joint motions, pressures that carry a load term, and a vibration-rich wrench
(a slow trend plus 2-12 Hz components and noise) that correlates with the pressures, so that pipelines and
models have something learnable. Deterministic for a given seed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from estimator._version import __version__
from estimator.episodes import Episode

__all__ = ["synthetic_episode", "tiny_fdn_checkpoint", "TINY_FDN"]

#: FDNConfig overrides of a tiny FDN (a few thousand parameters) for tests and examples
TINY_FDN = {"d_model": 16, "d_ff": 32, "n_heads": 2, "e_layers": 1, "n_filters": 4}


def synthetic_episode(
    n_samples: int = 3000,
    seed: int = 0,
    session: str = "soft",
    n_joints: int = 6,
    fs_hz: float = 100.0,
    name: str | None = None,
) -> Episode:
    """A plausible synthetic episode of ``n_samples`` samples at ``fs_hz`` (see module docstring)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples, dtype=np.float64) / fs_hz
    q0 = rng.uniform(-0.5, 0.5, n_joints)
    q = np.empty((n_samples, n_joints))
    for j in range(n_joints):
        freq = rng.uniform(0.02, 0.1)
        amp = 0.05 if j in (1, 2, 3) else 0.0
        q[:, j] = q0[j] + amp * np.sin(2 * np.pi * freq * t + rng.uniform(0, np.pi))
    contact = (t > 0.2 * t[-1]).astype(np.float64)
    scale = 3.0 if session == "stiff" else 1.0
    trend = (
        scale * 80.0 * contact[:, None] * (1 + 0.3 * np.sin(2 * np.pi * 0.15 * t)[:, None]) * rng.uniform(0.5, 1.5, 6)
    )
    vib = np.zeros((n_samples, 6))
    for k in range(6):
        for f in (2.5, 6.7, 11.0):
            vib[:, k] += rng.uniform(5, 25) * scale * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    wrench_base = trend + contact[:, None] * vib + rng.normal(0, 2.0, (n_samples, 6))
    wrench_base[:, 3:] *= 0.3
    mixing = rng.normal(0, 1e4, (6, n_joints))
    u = 2e6 * np.sin(q - q0) + wrench_base @ mixing + rng.normal(0, 2e4, (n_samples, n_joints)) + 1e4
    sensor_rotation = np.broadcast_to(np.eye(3), (n_samples, 3, 3)).copy()
    sensor_position = np.tile(np.array([1.2, 0.0, 0.4]), (n_samples, 1))
    metadata = {
        "name": name or f"synthetic_{session}_{seed}",
        "robot": "synthetic",
        "session": session,
        "seed": int(seed),
        "version": __version__,
        "sampling_rate_hz": float(fs_hz),
        "material": {"strength_scale": scale},
        "static_window_s": [0.0, float(0.15 * t[-1])],
    }
    extras = {"wrench_true_base": wrench_base.copy(), "contact": contact > 0}
    return Episode(t, q, u, wrench_base.copy(), sensor_rotation, sensor_position, metadata, extras)


def tiny_fdn_checkpoint(
    directory: str | os.PathLike[str],
    n_episodes: int = 4,
    n_samples: int = 600,
    steps: int = 20,
    seed: int = 0,
    model_overrides: dict | None = None,
) -> Path:
    """Train a tiny FDN on synthetic episodes with the project's own ``estimator.train.train`` and save it.

    Args:
        directory: output directory of the run; the checkpoint is ``<directory>/checkpoints/E1``.
        n_episodes: synthetic episodes (half soft, half stiff; one of each is held out as the test split).
        n_samples: samples per episode (>= 200 = L + T).
        steps: optimisation steps (one epoch, batch 16, window stride 10).
        seed: seed of the data and the training run.
        model_overrides: FDNConfig overrides (default :data:`TINY_FDN`).

    Returns:
        the checkpoint directory (loadable with ``estimator.load``). Takes a few seconds on one CPU thread.
    """
    from estimator.data import EpisodeArrays
    from estimator.signal import preprocess_episode
    from estimator.train import TrainConfig, train

    arrays = []
    for i in range(int(n_episodes)):
        session = "soft" if i % 2 == 0 else "stiff"
        p = preprocess_episode(synthetic_episode(n_samples, seed=seed * 1000 + i, session=session, name=f"tiny{i}"))
        arrays.append(EpisodeArrays(p.name, session, p.x, p.wrench, p.u_offset))
    test = [arrays[0].name, arrays[1].name] if len(arrays) > 2 else None
    cfg = TrainConfig(
        out_dir=str(directory), profile="tiny", model_overrides=dict(TINY_FDN if model_overrides is None else
                                                                     model_overrides),
        seed=int(seed), epochs=1, batch_size=16, lr=1e-3, window_stride=10, max_steps_per_epoch=int(steps),
        test_episodes=test, evaluate=False, figure=False, tensorboard=False, progress=False, save_optimizer=False,
    )
    return train(cfg, episodes=arrays).checkpoint
