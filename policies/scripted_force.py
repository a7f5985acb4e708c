"""Scripted baselines of the constant-force task (``fdn_env/ForceGrinding-v0``) and the privileged observation
they need.

* :class:`PositionOnlyForcePolicy` — open loop in force: the infeed is the set-point divided by a calibrated gain
  (N of normal force per unit action at the nominal material), so it is right on average and wrong by the ratio of
  the episode's material strength to the nominal one. It never looks at a force.
* :class:`TrueForcePController` — the same feed-forward plus a proportional correction on the low-passed **true**
  normal force, read from the ``normal_force`` key that :class:`TrueNormalForceObservation` adds.
* :func:`calibrate_force_gain` — the position-only policy's gain, measured on the env at the nominal material.

Both policies follow SB3's ``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``
on single or batched ``Dict`` observations (contract §4), so one evaluation harness runs them and SB3 models alike.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["PositionOnlyForcePolicy", "TrueForcePController", "TrueNormalForceObservation", "calibrate_force_gain"]


def _setpoint(obs: dict[str, np.ndarray]) -> tuple[np.ndarray, bool]:
    sp = np.asarray(obs["force_setpoint"], dtype=np.float64)
    batched = sp.ndim == 2
    return sp.reshape(-1), batched


class PositionOnlyForcePolicy:
    """Infeed action = set-point / ``gain`` (clipped to [-1, 1]); no force feedback.

    Args:
        gain: normal force per unit action at the nominal material, N (see :func:`calibrate_force_gain`).
    """

    def __init__(self, gain: float):
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f"PositionOnlyForcePolicy: gain must be finite and > 0 N, got {gain!r}")
        self.gain = float(gain)

    def predict(self, obs: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Action (1,) or (B, 1) float32 for a single or batched observation."""
        sp, batched = _setpoint(obs)
        action = np.clip(sp / self.gain, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
        return (action if batched else action[0]), state


class TrueForcePController:
    """Feed-forward + P(I) on the true normal force, clipped to [-1, 1]:
    ``a = (f_set + kp (f_set − f_lp) + ki ∫(f_set − f_lp) dt) / gain`` (``ki = 0``: the plain P controller).

    ``f_lp`` is the normal force (``obs["normal_force"]``, N, from :class:`TrueNormalForceObservation`) through a
    first-order low-pass of ``cutoff_hz`` (the cutting force's broadband fluctuation would otherwise drive the
    valve); its state (and the integral, clamped to ±``f_set / ki`` as anti-windup) is kept per batch row and
    cleared where ``episode_start`` is true.

    Args:
        gain: normal force per unit action at the nominal material, N.
        kp: proportional gain on the force error [2.0].
        ki: integral gain on the force error, 1/s [0.0].
        cutoff_hz: low-pass cut-off of the measured force, Hz [2.0].
        dt: control period, s [0.01].
    """

    def __init__(self, gain: float, kp: float = 2.0, ki: float = 0.0, cutoff_hz: float = 2.0, dt: float = 0.01):
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f"TrueForcePController: gain must be finite and > 0 N, got {gain!r}")
        if not (kp >= 0 and ki >= 0 and cutoff_hz > 0 and dt > 0):
            raise ValueError(f"TrueForcePController: need kp, ki >= 0, cutoff_hz > 0, dt > 0; got {kp}, {ki}, "
                             f"{cutoff_hz}, {dt}")
        self.gain, self.kp, self.ki, self.dt = float(gain), float(kp), float(ki), float(dt)
        tau = 1.0 / (2.0 * math.pi * cutoff_hz)
        self.alpha = dt / (tau + dt)
        self._f_lp: np.ndarray | None = None
        self._integral: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the filter and integrator state of every row."""
        self._f_lp = None
        self._integral = None

    def predict(self, obs: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Action (1,) or (B, 1) float32 for a single or batched observation with a ``normal_force`` key."""
        if "normal_force" not in obs:
            raise KeyError("TrueForcePController: the observation has no 'normal_force' key; wrap the env with "
                           "policies.scripted_force.TrueNormalForceObservation")
        sp, batched = _setpoint(obs)
        f = np.asarray(obs["normal_force"], dtype=np.float64).reshape(-1)
        if self._f_lp is None or self._integral is None or self._f_lp.shape != f.shape:
            self._f_lp, self._integral = f.copy(), np.zeros_like(f)
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
            self._f_lp[start], self._integral[start] = f[start], 0.0
        self._f_lp += self.alpha * (f - self._f_lp)
        error = sp - self._f_lp
        if self.ki > 0:
            bound = np.abs(sp) / self.ki
            self._integral = np.clip(self._integral + error * self.dt, -bound, bound)
        action = (sp + self.kp * error + self.ki * self._integral) / self.gain
        action = np.clip(action, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
        return (action if batched else action[0]), state


class TrueNormalForceObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds the privileged ``normal_force`` (1,) key — the true normal force ``info["normal_force"]``, N — to a
    ``Dict`` observation (for the true-force controller; not a sensor model).

    Args:
        env: an env with a ``Dict`` observation whose ``info`` holds ``normal_force`` (``ForceGrinding-v0``).
        bound: symmetric observation bound, N [5000.0].
    """

    def __init__(self, env: gym.Env, bound: float = 5000.0):
        gym.utils.RecordConstructorArgs.__init__(self, bound=bound)
        gym.Wrapper.__init__(self, env)
        if not isinstance(env.observation_space, spaces.Dict):
            raise TypeError(f"TrueNormalForceObservation: needs a Dict observation space, got {env.observation_space}")
        self.bound = float(bound)
        box = spaces.Box(-self.bound, self.bound, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Dict({**env.observation_space.spaces, "normal_force": box})

    def _add(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> dict[str, np.ndarray]:
        f = float(np.clip(np.nan_to_num(float(info["normal_force"])), -self.bound, self.bound))
        return {**obs, "normal_force": np.array([f], dtype=np.float32)}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._add(obs, info), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._add(obs, info), reward, terminated, truncated, info


def calibrate_force_gain(env: gym.Env, seeds: tuple[int, ...] = (10_000, 10_001, 10_002), action: float = 0.3,
                         settle_s: float = 2.0) -> float:
    """Normal force per unit action, N: the mean in-contact normal force under a constant ``action`` after
    ``settle_s`` of feed, divided by ``action``, at the nominal material (the geometric mean of the env's
    ``strength_range``) and the mid feed, averaged over ``seeds``.
    """
    base = env.unwrapped
    options: dict[str, Any] = {}
    strength_range = getattr(base, "strength_range", None)
    if strength_range is not None:
        options["strength_scale"] = float(math.sqrt(strength_range[0] * strength_range[1]))
    feed_range = getattr(base, "feed_range", None)
    if feed_range is not None:
        options["feed"] = 0.5 * (feed_range[0] + feed_range[1])
    static_s = float(getattr(base, "static_seconds", 0.0))
    forces = []
    for seed in seeds:
        env.reset(seed=int(seed), options=options)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(np.array([action], dtype=np.float32))
            done = terminated or truncated
            if info["contact"] and info["t"] >= static_s + settle_s:
                forces.append(float(info["normal_force"]))
    if not forces:
        raise RuntimeError("calibrate_force_gain: no in-contact sample after the settling time")
    return float(np.mean(forces)) / float(action)
