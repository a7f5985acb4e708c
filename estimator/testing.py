"""Synthetic episode records for tests, benchmarks and examples (no simulator needed).

The signals are smooth joint motions, pressures that carry a load term, and a vibration-rich wrench
(a slow trend plus 2-12 Hz components and noise) that correlates with the pressures, so that pipelines and
models have something learnable. Deterministic for a given seed.
"""

from __future__ import annotations

import numpy as np

from estimator._version import __version__
from estimator.episodes import Episode

__all__ = ["synthetic_episode"]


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
