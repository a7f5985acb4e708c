"""Admittance (impedance) normal-force controller for constant-force grinding, as an SB3-style policy.

The hydraulic arm is velocity/position controlled (valves + inner joint loops), so the force loop is an
**admittance** outer loop along the surface normal with zero stiffness (explicit PI force control), while the
task keeps the tangential axes motion controlled (the feed along −x and the pitch hold of ``ForceGrinding-v0``):

    ``D_d ẋ_n = (F_d − F̂_n) + (1/T_i) ∫ (F_d − F̂_n) dt``  →  ``v_n = k_p e + k_i ∫ e dt``,  ``e = F_d − F̂_n``

with ``k_p = 1/D_d`` [m/(N·s)] and ``k_i = k_p/T_i`` [m/(N·s²)]; ``v_n`` > 0 moves the drum into the material.
On this task the normal force grows with the infeed *rate* (the drum cuts its way down), so the integral term
carries the steady infeed and the proportional term sets the damping of the loop. ``F̂_n`` is the normal force of
the wrench estimate (``normal_force`` of ``ForceGrinding-v0``: ``-w_z``, sensor convention) through a first-order
low-pass at ``force_filter_hz`` (the cutting force is vibration rich; the set-point is a slow quantity).

Limits and safety logic, every tick:

* **velocity limit**: ``|v_n| <= max_speed`` (into the material) / ``max_retract_speed`` (out);
* **uncertainty slow-down**: the infeed limit is scaled by ``min(1, std_ref / σ_n)`` (σ_n = the estimate's std of
  the normal force), and set to ``invalid_speed`` (default 0: hold the depth) while ``wrench_valid`` is False;
* **force limit**: when the conservative force ``F̂_n + k_sigma σ_n`` exceeds ``limit_margin × force_limit`` the
  drum retracts at ``max_retract_speed × overshoot`` (proportional to the excess) regardless of the PI output;
* **set-point**: clipped to ``[0, limit_margin × force_limit − k_sigma σ_n]`` (never aim into the guard);
* **anti-windup**: back-calculation (the integrator is driven by ``(v_sat − v) / (k_i T_t)``), frozen while the
  estimate is invalid, and clamped to ``±max_speed / k_i``.

The controller is a policy (contract §4): ``predict(obs, state=None, episode_start=None, deterministic=True) ->
(action, state)`` on the ``Dict`` observation of ``ForceGrinding-v0`` wrapped with a wrench observation, reading
``force_setpoint`` and ``wrench_mean`` / ``wrench_std`` / ``wrench_valid`` (``(H·6,)`` or ``(H, 6)``; horizon
``horizon_index``), single or batched (B envs; the per-env state lives in the controller and ``episode_start``
resets it). ``action = v_n / max_normal_speed`` in [−1, 1]. Gains and limits live in
``configs/policies/impedance.yaml``; :meth:`ImpedanceController.from_config` loads them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

__all__ = ["ImpedanceGains", "ImpedanceController", "OpenLoopFeed"]


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains and limits of :class:`ImpedanceController` (SI units).

    Attributes:
        kp: proportional admittance gain ``1/D_d``, m/s per N of force error.
        ki: integral gain, m/s per N·s.
        force_filter_hz: cut-off of the first-order low-pass on the estimated normal force, Hz (0: none).
        max_speed: infeed speed limit into the material, m/s.
        max_retract_speed: speed limit out of the material, m/s.
        force_limit: hard normal-force limit, N (None: the env's ``force_limit``).
        limit_margin: fraction of the force limit at which the force guard retracts.
        k_sigma: multiples of the estimate's std added to the force for the guard.
        std_ref: normal-force std up to which the full infeed limit is allowed, N.
        invalid_speed: infeed limit while the estimate is invalid, m/s (0 holds the depth).
        tracking_time_s: anti-windup back-calculation time constant, s.
        horizon_index: which horizon of the wrench estimate to use.
        max_normal_speed: the env's infeed speed for action 1, m/s (None: the env's).
        dt: control period, s.
    """

    kp: float = 2.0e-5
    ki: float = 8.0e-5
    force_filter_hz: float = 3.0
    max_speed: float = 0.008
    max_retract_speed: float = 0.004
    force_limit: float | None = None
    limit_margin: float = 0.85
    k_sigma: float = 1.0
    std_ref: float = 60.0
    invalid_speed: float = 0.0
    tracking_time_s: float = 0.05
    horizon_index: int = 0
    max_normal_speed: float | None = None
    dt: float = 0.01

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"ImpedanceGains.{f.name} must be a finite number, got {v!r}")
        for name in ("kp", "ki", "force_filter_hz", "invalid_speed", "k_sigma"):
            if getattr(self, name) < 0:
                raise ValueError(f"ImpedanceGains.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("max_speed", "max_retract_speed", "std_ref", "tracking_time_s", "dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ImpedanceGains.{name} must be > 0, got {getattr(self, name)!r}")
        if self.kp == 0 and self.ki == 0:
            raise ValueError("ImpedanceGains: kp and ki cannot both be 0 (no force feedback)")
        if not 0 < self.limit_margin <= 1:
            raise ValueError(f"ImpedanceGains.limit_margin must be in (0, 1], got {self.limit_margin!r}")
        for name in ("force_limit", "max_normal_speed"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"ImpedanceGains.{name} must be > 0 (or None), got {v!r}")
        if int(self.horizon_index) != self.horizon_index or self.horizon_index < 0:
            raise ValueError(f"ImpedanceGains.horizon_index must be an index >= 0, got {self.horizon_index!r}")
        if self.invalid_speed > self.max_speed:
            raise ValueError(f"ImpedanceGains.invalid_speed ({self.invalid_speed}) must not exceed max_speed "
                             f"({self.max_speed})")

    def as_dict(self) -> dict:
        """JSON-serialisable gains."""
        return asdict(self)


def _as_batch(x: Any, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    return arr.reshape(1, -1) if arr.ndim <= 1 else arr.reshape(arr.shape[0], -1)


class ImpedanceController:
    """Admittance normal-force controller (see the module docstring); a policy with SB3's ``predict``.

    Args:
        gains: :class:`ImpedanceGains`, a dict of its fields, or None (defaults).
        env: optional env to read ``force_limit`` and ``max_normal_speed`` from (when the gains leave them None).
        **overrides: fields of :class:`ImpedanceGains` to replace.

    Raises:
        ValueError: negative/non-finite gains or limits, or an observation with a non-finite set-point.
    """

    def __init__(self, gains: ImpedanceGains | dict | None = None, env: Any = None, **overrides: Any):
        if gains is None:
            gains = ImpedanceGains()
        elif isinstance(gains, dict):
            gains = ImpedanceGains(**gains)
        elif not isinstance(gains, ImpedanceGains):
            raise TypeError(f"ImpedanceController: gains must be ImpedanceGains, a dict or None, "
                            f"got {type(gains).__name__}")
        if overrides:
            gains = replace(gains, **overrides)
        if env is not None:
            base = getattr(env, "unwrapped", env)
            if gains.force_limit is None and hasattr(base, "force_limit"):
                gains = replace(gains, force_limit=float(base.force_limit))
            if gains.max_normal_speed is None and hasattr(base, "max_normal_speed"):
                gains = replace(gains, max_normal_speed=float(base.max_normal_speed))
            if hasattr(base, "dt"):
                gains = replace(gains, dt=float(base.dt))
        if gains.force_limit is None or gains.max_normal_speed is None:
            raise ValueError("ImpedanceController: force_limit and max_normal_speed must be given (or an env that "
                             "has them)")
        self.gains = gains
        g = gains
        self._alpha = 1.0 if g.force_filter_hz == 0 else 1.0 - math.exp(-2.0 * math.pi * g.force_filter_hz * g.dt)
        self._integral = np.zeros(0)
        self._force_lp = np.zeros(0)
        self._fresh = np.zeros(0, dtype=bool)
        self.last: dict[str, np.ndarray] = {}

    @classmethod
    def from_config(cls, path: str | None = None, env: Any = None, **overrides: Any) -> ImpedanceController:
        """Build from a YAML file of :class:`ImpedanceGains` fields (default ``configs/policies/impedance.yaml``)."""
        from configs import load_yaml

        data = dict(load_yaml(path or "policies/impedance.yaml"))
        return cls(ImpedanceGains(**data), env=env, **overrides)

    # ------------------------------------------------------------------------------------------------
    def reset(self, env_ids: Any = None) -> None:
        """Clear the integrator and filter state (all envs, or the given indices / bool mask)."""
        if env_ids is None:
            self._integral = np.zeros(0)
            self._force_lp = np.zeros(0)
            self._fresh = np.zeros(0, dtype=bool)
            return
        self._ensure(self._integral.shape[0])
        self._integral[env_ids] = 0.0
        self._fresh[env_ids] = True

    def _ensure(self, n: int) -> None:
        if self._integral.shape[0] != n:
            self._integral = np.zeros(n)
            self._force_lp = np.zeros(n)
            self._fresh = np.ones(n, dtype=bool)

    def _estimate(self, obs: dict, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        for key in ("wrench_mean", "wrench_std", "wrench_valid"):
            if key not in obs:
                raise KeyError(f"ImpedanceController: observation has no {key!r}; wrap the env with a wrench "
                               f"observation (fdn_env.wrappers) first")
        k = self.gains.horizon_index
        mean = _as_batch(obs["wrench_mean"], "wrench_mean").reshape(n, -1, 6)
        std = _as_batch(obs["wrench_std"], "wrench_std").reshape(n, -1, 6)
        if k >= mean.shape[1]:
            raise ValueError(f"ImpedanceController: horizon_index {k} but the estimate has {mean.shape[1]} horizons")
        valid = np.asarray(obs["wrench_valid"]).reshape(n, -1)[:, 0] > 0.5
        fn = -mean[:, k, 2]  # normal force on the drum = -w_z (sensor convention, ForceGrinding-v0.normal_force)
        sn = np.abs(std[:, k, 2])
        finite = np.isfinite(fn) & np.isfinite(sn)
        return np.where(finite, fn, 0.0), np.where(finite, sn, np.inf), valid & finite

    def predict(self, obs: dict, state: Any = None, episode_start: Any = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        """One control step: action (1,) float32 for a single observation, (B, 1) for a batched one."""
        g = self.gains
        sp_raw = np.asarray(obs["force_setpoint"], dtype=np.float64)
        batched = sp_raw.ndim == 2
        setpoint = sp_raw.reshape(-1)
        n = setpoint.shape[0]
        if not np.all(np.isfinite(setpoint)):
            raise ValueError(f"ImpedanceController: force_setpoint must be finite, got {setpoint.tolist()}")
        self._ensure(n)
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.shape == (n,) and starts.any():
                self._integral[starts] = 0.0
                self._fresh[starts] = True
        fn, sn, valid = self._estimate(obs, n)
        # low-passed normal force (restarted at the first valid sample of an episode)
        init = self._fresh & valid
        self._force_lp[init] = fn[init]
        self._fresh[init] = False
        upd = valid & ~init
        self._force_lp[upd] += self._alpha * (fn[upd] - self._force_lp[upd])
        f_hat = self._force_lp
        guard = g.limit_margin * g.force_limit
        sigma = np.where(np.isfinite(sn), sn, 0.0)
        sp = np.minimum(np.maximum(setpoint, 0.0), np.maximum(guard - g.k_sigma * sigma, 0.0))
        err = sp - f_hat
        v = g.kp * err + g.ki * self._integral
        # limits: uncertainty slow-down, invalid estimate, force guard
        scale = np.minimum(1.0, g.std_ref / np.maximum(sn, 1e-9))
        down_lim = np.where(valid, g.max_speed * scale, g.invalid_speed)
        v_sat = np.minimum(np.maximum(v, -g.max_retract_speed), down_lim)
        f_cons = f_hat + g.k_sigma * sigma
        over = valid & (f_cons > guard)
        excess = np.minimum(np.maximum((f_cons - guard) / max(0.1 * guard, 1e-9), 0.25), 1.0)
        v_sat = np.where(over, -g.max_retract_speed * excess, v_sat)
        # anti-windup: back-calculation, frozen while invalid, clamped
        if g.ki > 0:
            d_int = err + (v_sat - v) / (g.ki * g.tracking_time_s)
            self._integral = np.where(valid, self._integral + d_int * g.dt, self._integral)
            lim = g.max_speed / g.ki
            self._integral = np.minimum(np.maximum(self._integral, -lim), lim)
        action = np.minimum(np.maximum(v_sat / g.max_normal_speed, -1.0), 1.0).astype(np.float32).reshape(n, 1)
        self.last = {"force_estimate": f_hat.copy(), "force_std": sn.copy(), "valid": valid.copy(),
                     "speed": v_sat.copy(), "speed_limit": down_lim.copy(), "guard": over.copy()}
        return (action if batched else action[0]), state


class OpenLoopFeed:
    """No force feedback: a scripted infeed to a fixed depth (the "open loop" row of ``fdn closed-loop``).

    The drum moves into the material at ``speed`` until the observed ``depth_error`` of ``ForceGrinding-v0``
    (target − cut depth, m) reaches ``-depth`` (i.e. ``depth`` below the start depth), then holds that depth while
    the task traverses (a P loop on the depth error with gain ``depth_gain``).

    Args:
        depth: infeed depth below the start depth, m.  speed: plunge speed, m/s.  depth_gain: 1/s.
        max_normal_speed: the env's speed for action 1, m/s (or ``env=`` to read it).
    """

    def __init__(self, depth: float = 1.0e-3, speed: float = 0.001, depth_gain: float = 2.0,
                 max_normal_speed: float | None = None, env: Any = None):
        if max_normal_speed is None and env is not None:
            max_normal_speed = float(getattr(env, "unwrapped", env).max_normal_speed)
        for name, v in (("depth", depth), ("speed", speed), ("depth_gain", depth_gain),
                        ("max_normal_speed", max_normal_speed)):
            if v is None or not (math.isfinite(v) and v > 0):
                raise ValueError(f"OpenLoopFeed: {name} must be finite and > 0, got {v!r}")
        self.depth, self.speed, self.depth_gain = float(depth), float(speed), float(depth_gain)
        self.max_normal_speed = float(max_normal_speed)

    def reset(self, env_ids: Any = None) -> None:
        """Stateless; present for the harness."""

    def predict(self, obs: dict, state: Any = None, episode_start: Any = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        de = np.asarray(obs["depth_error"], dtype=np.float64)
        batched = de.ndim == 2
        extra = -de.reshape(-1)  # depth cut beyond the start depth, m (depth_error = start − depth)
        v = np.clip(self.depth_gain * (self.depth - extra), -self.speed, self.speed)
        action = np.clip(v / self.max_normal_speed, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
        return (action if batched else action[0]), state
