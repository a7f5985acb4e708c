"""``fdn_env/ForceGrinding-v0``: constant-force grinding on the simulated hydraulic arm (a task over the physics).

The industry-standard robotic grinding task: the drum traverses the block along −x at the episode's feed rate
(applied by the task) while the agent commands the velocity along the surface normal (−z, into the material) so
that the **normal contact force tracks a set-point**. The physics is :class:`fdn_env.sim.GrindingSimulator`
(unchanged); this module is only the task — observation, action mapping, reward, termination.

Why force information matters: the normal force grows with the infeed rate *and* with the material strength, and
both the set-point and the strength are drawn per episode (``setpoint_range``, ``strength_range``), so the infeed
that holds the set-point cannot be predicted from the set-point and proprioception alone; an agent must sense
(or estimate) the force. ``benchmarks/bench_force_task.py`` measures a scripted position-only policy against a
true-force P controller.

* **Observation** (``gymnasium.spaces.Dict``, all float32, finite bounds, fresh arrays):

  =====================  =====  ======  ====================================================================
  key                    shape  unit    meaning
  =====================  =====  ======  ====================================================================
  ``q``                  (6,)   rad     joint positions J1..J6
  ``qvel``               (6,)   rad/s   joint velocities
  ``dp``                 (6,)   Pa      joint differential pressures (the actuation signal ``u``; load pressures
                                       with ``sim_config={"actuation_signal": "load"}``)
  ``tool_position``      (3,)   m       drum centre, base frame
  ``depth_error``        (1,)   m       ``target_depth`` − current cut depth (target: the start depth by default)
  ``force_setpoint``     (1,)   N       the episode's normal-force set-point, in [0, ``setpoint_range[1]``]
  ``traverse_progress``  (1,)   –       fraction of the planned traverse done, in [0, 1]
  =====================  =====  ======  ====================================================================

  No wrench: add one with ``gym.make(id, wrench_source=...)`` / ``fdn_env.wrappers.WrenchObservation``.
* **Action**: Box (1,) in [−1, 1] = commanded drum velocity along −z (into the material) ×
  ``max_normal_speed`` m/s. The task adds the feed (−x at the episode's feed rate) and a pitch hold
  (``pitch_gain``), and turns the drum velocity into J2–J4 valve commands through the simulator's IK. During the
  first ``static_seconds`` of an episode the drum is held still (zero velocity, action ignored) — the static
  phase an estimator uses for its actuation offset; the drum starts 0.8 mm behind the end wall of a pre-cut slot
  (simulator ``start: "slot"``), so contact begins within about 1 s of the static phase.
* **Reward** (:mod:`fdn_env.envs.force_reward`): true normal-force error, removal, force limit, workspace; each
  term in ``info``; the force-error term starts after the static phase.
* **Termination**: the drum centre leaves the workspace box (``terminate_outside_workspace``), or the normal force
  exceeds ``force_limit`` with ``terminate_over_limit``. **Truncation**: ``static_seconds + episode_seconds``
  elapsed, or the physics diverged (``info["diverged"]``; that step costs ``-divergence_penalty``).
* **info**: every ``Grinding-v0`` key (``t``, ``wrench``, ``ft_raw``, ``removed_volume``, ``contact``, ``depth``,
  ``tool_position``, ``diverged``, ``session``, ``valve_command``; ``reward_depth`` and ``reward_force`` are 0.0 —
  Grinding-v0's terms, not part of this reward) plus ``ft_base`` (raw F/T rotated into the base frame, (6,)),
  ``normal_force`` (true, N), ``force_setpoint`` (N), ``force_error`` (true normal force − set-point, N),
  ``force_limit`` (N), ``over_limit`` (bool), ``depth_error`` (m), ``traverse_progress``, ``static`` (bool: the
  static phase), ``strength_scale`` and ``feed`` (m/s) of the episode, and the four reward terms.

Reset options: ``force_setpoint`` (N), ``strength_scale``, ``feed`` (m/s) pin the per-episode draws; ``session``
("soft" | "stiff" | "random"); ``sim_params`` (dict merged into ``GrindingSimulator.reset(params=...)``). The same
seed gives a bitwise-identical episode.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering unless the user chose a backend

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402

from fdn_env.envs.force_reward import FORCE_REWARD_TERMS, ForceGrindingReward  # noqa: E402
from fdn_env.envs.grinding_env import GrindingEnv  # noqa: E402
from fdn_env.envs.spaces import OBSERVATION_BOUNDS, OBSERVATION_FIELDS, validate_action  # noqa: E402
from fdn_env.sim import GrindingSimulator  # noqa: E402

__all__ = ["ForceGrindingEnv", "normal_force", "FORCE_OBSERVATION_KEYS"]

SESSIONS = ("soft", "stiff")
#: observation keys in order (contract §3)
FORCE_OBSERVATION_KEYS = (*(name for name, _, _ in OBSERVATION_FIELDS), "force_setpoint", "traverse_progress")
_RESET_OPTIONS = frozenset({"force_setpoint", "strength_scale", "feed", "session", "sim_params"})


def normal_force(wrench_base: np.ndarray) -> float | np.ndarray:
    """The normal (z) contact force the material exerts on the drum, N; positive when it pushes the drum up.

    ``wrench_base`` is a wrench in the **sensor convention**, base frame (fx, fy, fz, mx, my, mz): the simulator's
    true wrench ``info["wrench"]``, the processed (offset-free) sensor reading, or an estimator's forecast of it.
    The sensor reports the reaction of the contact force (``-F_contact``, see :mod:`fdn_env.sim`), so the normal
    force on the drum is ``-wrench_base[..., 2]``.

    Args:
        wrench_base: (6,) or (..., 6) wrench, N / Nm.

    Returns:
        a float for a (6,) input, else an array of shape ``wrench_base.shape[:-1]``.
    """
    w = np.asarray(wrench_base, dtype=np.float64)
    if w.ndim == 0 or w.shape[-1] != 6:
        raise ValueError(f"normal_force: wrench_base must have shape (6,) or (..., 6), got {w.shape}")
    fn = -w[..., 2]
    return float(fn) if w.ndim == 1 else fn


def _box(bound_low: float, bound_high: float, size: int) -> spaces.Box:
    return spaces.Box(low=np.float32(bound_low), high=np.float32(bound_high), shape=(size,), dtype=np.float32)


class ForceGrindingEnv(gym.Env):
    """Constant-force grinding (see the module docstring).

    Args:
        session: block/feed session of the physics parameters, ``"soft"``, ``"stiff"`` or ``"random"`` ["soft"].
        episode_seconds: length of the feed phase after the static phase, s [10.0].
        static_seconds: initial static phase (drum held, action ignored), s [0.5].
        setpoint_range: (lo, hi) of the per-episode normal-force set-point, uniform, N [(50, 200)]; hi also bounds
            the ``force_setpoint`` observation.
        strength_range: (lo, hi) of the per-episode material strength scale (log-uniform), overriding the
            session's; None keeps the session's strength [(0.8, 2.0)].
        feed_range: (lo, hi) of the per-episode feed rate along −x, uniform, m/s [(1.0e-3, 2.0e-3)].
        max_normal_speed: infeed speed (along −z) for action 1, m/s [0.008].
        pitch_gain: pitch hold, commanded pitch rate = −gain × tool pitch, 1/s [2.0].
        target_depth: cut depth of the ``depth_error`` observation, m; None = the episode's start depth [None].
        workspace_low, workspace_high: (3,) corners of the allowed drum-centre box, base frame, m; None derives them
            from the block: x within 0.3 m of its ends, |y| <= 0.3 m, z from 3 cm below the original surface (a cut
            about 0.1 m deep) to 0.5 m above it.
        terminate_outside_workspace: end the episode when the drum leaves the box [True].
        terminate_over_limit: end the episode when the true normal force exceeds ``force_limit`` [False].
        force_error_weight, force_error_scale, force_error_clip, removal_weight, force_limit, force_limit_weight,
            workspace_weight, force_limit_clip, divergence_penalty: reward parameters, see
            :class:`fdn_env.envs.force_reward.ForceGrindingReward` [1.0, None (relative), 2.0, 1.0, 300.0 N, 5.0,
            10.0, 1.0, 500.0].
        sim_config: configuration passed to :class:`fdn_env.sim.GrindingSimulator` [None].
        sim_params: default overrides for ``GrindingSimulator.reset(params=...)``; ``start``, ``seconds``,
            ``strength_scale`` and ``feed`` are set by the task [None].
        render_mode, width, height, camera: rendering as in ``Grinding-v0`` (None or ``"rgb_array"``; frame size
            in pixels [480, 360]; camera name/id, None = the "side" camera).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        session: str = "soft",
        episode_seconds: float = 10.0,
        static_seconds: float = 0.5,
        setpoint_range: Sequence[float] = (50.0, 200.0),
        strength_range: Sequence[float] | None = (0.8, 2.0),
        feed_range: Sequence[float] = (1.0e-3, 2.0e-3),
        max_normal_speed: float = 0.008,
        pitch_gain: float = 2.0,
        target_depth: float | None = None,
        workspace_low: Sequence[float] | None = None,
        workspace_high: Sequence[float] | None = None,
        terminate_outside_workspace: bool = True,
        terminate_over_limit: bool = False,
        force_error_weight: float = ForceGrindingReward.force_error_weight,
        force_error_scale: float | None = ForceGrindingReward.force_error_scale,
        force_error_clip: float = ForceGrindingReward.force_error_clip,
        removal_weight: float = ForceGrindingReward.removal_weight,
        force_limit: float = ForceGrindingReward.force_limit,
        force_limit_weight: float = ForceGrindingReward.force_limit_weight,
        workspace_weight: float = ForceGrindingReward.workspace_weight,
        force_limit_clip: float = ForceGrindingReward.force_limit_clip,
        divergence_penalty: float = ForceGrindingReward.divergence_penalty,
        sim_config: dict[str, Any] | None = None,
        sim_params: dict[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        camera: str | int | None = None,
    ):
        if session not in (*SESSIONS, "random"):
            raise ValueError(f"ForceGrindingEnv: session must be 'soft', 'stiff' or 'random', got {session!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"ForceGrindingEnv: render_mode must be None or one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        if not episode_seconds > 0 or not static_seconds >= 0:
            raise ValueError(
                f"ForceGrindingEnv: need episode_seconds > 0 and static_seconds >= 0, got {episode_seconds!r}, "
                f"{static_seconds!r}"
            )
        if not max_normal_speed > 0:
            raise ValueError(f"ForceGrindingEnv: max_normal_speed must be > 0 m/s, got {max_normal_speed!r}")
        self.setpoint_range = self._range("setpoint_range", setpoint_range, low=0.0)
        self.strength_range = None if strength_range is None else self._range("strength_range", strength_range, 0.0)
        if self.strength_range is not None and self.strength_range[0] <= 0:
            raise ValueError(f"ForceGrindingEnv: strength_range must be > 0, got {strength_range!r}")
        self.feed_range = self._range("feed_range", feed_range, low=0.0)
        self.session = session
        self.episode_seconds = float(episode_seconds)
        self.static_seconds = float(static_seconds)
        self.max_normal_speed = float(max_normal_speed)
        self.pitch_gain = float(pitch_gain)
        self.target_depth = None if target_depth is None else float(target_depth)
        self.terminate_outside_workspace = bool(terminate_outside_workspace)
        self.terminate_over_limit = bool(terminate_over_limit)
        self.reward_fn = ForceGrindingReward(
            force_error_weight, force_error_scale, force_error_clip, removal_weight, force_limit,
            force_limit_weight, workspace_weight, force_limit_clip, divergence_penalty,
        )
        self.force_limit = self.reward_fn.force_limit
        self.sim_params = dict(sim_params or {})
        self.render_mode = render_mode
        self.width, self.height, self.camera = int(width), int(height), camera
        self._renderer = None
        self.sim = GrindingSimulator(sim_config)
        self.dt = float(self.sim.dt)
        g = self.sim.geometry
        low = [g.block_x0 - 0.3, -0.3, g.block_top - 0.03] if workspace_low is None else workspace_low
        high = [g.block_x1 + 0.3, 0.3, g.block_top + 0.5] if workspace_high is None else workspace_high
        self.workspace_low = np.asarray(low, dtype=np.float64)
        self.workspace_high = np.asarray(high, dtype=np.float64)
        if self.workspace_low.shape != (3,) or self.workspace_high.shape != (3,):
            raise ValueError(
                f"ForceGrindingEnv: workspace_low/high must have shape (3,), got {self.workspace_low.shape}, "
                f"{self.workspace_high.shape}"
            )
        if not np.all(self.workspace_low < self.workspace_high):
            raise ValueError(
                f"ForceGrindingEnv: workspace_low {self.workspace_low} must be below workspace_high "
                f"{self.workspace_high}"
            )
        bounds = {name: (-OBSERVATION_BOUNDS[name], OBSERVATION_BOUNDS[name]) for name, _, _ in OBSERVATION_FIELDS}
        bounds["force_setpoint"] = (0.0, self.setpoint_range[1])
        bounds["traverse_progress"] = (0.0, 1.0)
        sizes = {name: size for name, size, _ in OBSERVATION_FIELDS} | {"force_setpoint": 1, "traverse_progress": 1}
        self._bounds = {k: (np.float32(bounds[k][0]), np.float32(bounds[k][1])) for k in FORCE_OBSERVATION_KEYS}
        self.observation_space = spaces.Dict({k: _box(*bounds[k], sizes[k]) for k in FORCE_OBSERVATION_KEYS})
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(1,), dtype=np.float32)
        self._static_steps = int(round(self.static_seconds / self.dt))
        self._max_steps = self._static_steps + max(int(round(self.episode_seconds / self.dt)), 1)
        # per-episode state
        self._setpoint = 0.0
        self._strength = 1.0
        self._feed = 0.0
        self._session_now = "soft"
        self._depth_target = 0.0
        self._x_feed_start = 0.0
        self._last_step: Any = None
        self._last_obs: dict[str, np.ndarray] | None = None
        self._last_removed = 0.0
        self._steps = 0
        self._ended = True

    @staticmethod
    def _range(name: str, value: Sequence[float], low: float) -> tuple[float, float]:
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(f"ForceGrindingEnv: {name} must be a (lo, hi) pair, got {value!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and low <= lo <= hi):
            raise ValueError(f"ForceGrindingEnv: {name} must satisfy {low} <= lo <= hi (finite), got {value!r}")
        return lo, hi

    # ------------------------------------------------------------------------------------------------------
    @property
    def u_kind(self) -> str:
        """What the ``dp`` observation (an estimator's ``u``) is: ``"differential_pressure_pa"`` or
        ``"load_pressure_pa"`` (``sim_config={"actuation_signal": "load"}``)."""
        return self.sim.u_kind

    @property
    def force_setpoint(self) -> float:
        """The current episode's normal-force set-point, N."""
        return self._setpoint

    def _progress(self, s: Any) -> float:
        planned = self._feed * self.episode_seconds
        done = self._x_feed_start - float(s.tool_position[0])
        return min(max(done / planned, 0.0), 1.0) if planned > 0 else 0.0

    def _observation(self, s: Any) -> dict[str, np.ndarray]:
        values = {
            "q": s.q,
            "qvel": s.qvel,
            "dp": s.dp,
            "tool_position": s.tool_position,
            "depth_error": (self._depth_target - s.depth,),
            "force_setpoint": (self._setpoint,),
            "traverse_progress": (self._progress(s),),
        }
        obs = {}
        for key in FORCE_OBSERVATION_KEYS:
            arr = np.array(values[key], dtype=np.float32)  # fresh
            np.nan_to_num(arr, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
            lo, hi = self._bounds[key]
            np.clip(arr, lo, hi, out=arr)
            obs[key] = arr
        return obs

    def _outside(self, tool_position: np.ndarray) -> bool:
        p = np.asarray(tool_position)
        return not bool(np.all(p >= self.workspace_low) and np.all(p <= self.workspace_high))

    @staticmethod
    def _finite(s: Any) -> bool:
        total = float(np.concatenate((s.q, s.qvel, s.dp, s.tool_position, s.wrench_true_base, s.ft_raw)).sum())
        return math.isfinite(total + float(s.depth) + float(s.removed_volume))

    def _info(
        self, s: Any, terms: dict[str, float], diverged: bool, valve: np.ndarray, static: bool
    ) -> dict[str, Any]:
        fn = normal_force(s.wrench_true_base)
        rot = np.asarray(s.sensor_rotation, dtype=np.float64)
        ft = np.asarray(s.ft_raw, dtype=np.float64)
        info: dict[str, Any] = {
            "t": float(s.t),
            "wrench": np.array(s.wrench_true_base, dtype=np.float64),
            "ft_raw": ft.copy(),
            "ft_base": np.concatenate((rot @ ft[:3], rot @ ft[3:])),
            "removed_volume": float(s.removed_volume),
            "contact": bool(s.contact),
            "depth": float(s.depth),
            "depth_error": self._depth_target - float(s.depth),
            "tool_position": np.array(s.tool_position, dtype=np.float64),
            "diverged": bool(diverged),
            "session": self._session_now,
            "valve_command": np.array(valve, dtype=np.float64),
            "reward_depth": 0.0,
            "reward_force": 0.0,
            "normal_force": fn,
            "force_setpoint": self._setpoint,
            "force_error": fn - self._setpoint,
            "force_limit": self.force_limit,
            "over_limit": bool(fn > self.force_limit),
            "traverse_progress": self._progress(s),
            "static": bool(static),
            "strength_scale": self._strength,
            "feed": self._feed,
        }
        info.update(terms)
        return info

    # ------------------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode (see the module docstring for ``options``); returns ``(obs, info)``."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - _RESET_OPTIONS
        if unknown:
            raise ValueError(f"ForceGrindingEnv: unknown reset options {sorted(unknown)}; accepted: "
                             f"{sorted(_RESET_OPTIONS)}")
        rng = self.np_random
        session = options.get("session", self.session)
        if session == "random":
            session = SESSIONS[int(rng.integers(len(SESSIONS)))]
        if session not in SESSIONS:
            raise ValueError(f"ForceGrindingEnv: reset option session must be 'soft', 'stiff' or 'random', "
                             f"got {session!r}")
        # every draw happens whether or not an option pins it, so pinning one keeps the others' values
        setpoint = float(rng.uniform(*self.setpoint_range))
        strength = None if self.strength_range is None else float(np.exp(rng.uniform(*np.log(self.strength_range))))
        feed = float(rng.uniform(*self.feed_range))
        sim_seed = int(rng.integers(2**31 - 1))
        setpoint = float(options.get("force_setpoint", setpoint))
        if not 0.0 <= setpoint <= self.setpoint_range[1]:
            raise ValueError(f"ForceGrindingEnv: reset option force_setpoint must be in [0, {self.setpoint_range[1]}] "
                             f"N (the observation bound), got {setpoint!r}")
        feed = float(options.get("feed", feed))
        if not (math.isfinite(feed) and feed >= 0):
            raise ValueError(f"ForceGrindingEnv: reset option feed must be finite and >= 0 m/s, got {feed!r}")
        params = {**self.sim_params, **dict(options.get("sim_params") or {})}
        params.update(start="slot", seconds=self.static_seconds + self.episode_seconds, feed=max(feed, 1e-4))
        if "strength_scale" in options:
            strength = float(options["strength_scale"])
        if strength is not None:
            if not (math.isfinite(strength) and strength > 0):
                raise ValueError(f"ForceGrindingEnv: strength_scale must be finite and > 0, got {strength!r}")
            params["strength_scale"] = strength
        s = self.sim.reset(seed=sim_seed, session=session, params=params)
        self._session_now = session
        self._setpoint, self._feed = setpoint, feed
        self._strength = float(self.sim.session_params.material.strength_scale)
        self._depth_target = float(s.depth) if self.target_depth is None else self.target_depth
        self._x_feed_start = float(s.tool_position[0])
        self._last_step = s
        self._last_removed = float(s.removed_volume)
        self._steps = 0
        self._ended = False
        obs = self._observation(s)
        self._last_obs = {k: v.copy() for k, v in obs.items()}
        return obs, self._info(s, dict.fromkeys(FORCE_REWARD_TERMS, 0.0), False, np.zeros(3), self._static_steps > 0)

    def step(self, action):
        """Apply ``action`` for one 10 ms tick; returns ``(obs, reward, terminated, truncated, info)``."""
        if self._ended:
            raise RuntimeError("ForceGrindingEnv: the episode has ended (or reset() was not called); call reset()")
        a = validate_action(action, self.action_space)
        static = self._steps < self._static_steps
        if static:
            v_xz = np.zeros(2)
        else:
            v_xz = np.array([-self._feed, -float(a[0]) * self.max_normal_speed])
        pitch_rate = -self.pitch_gain * float(self._last_step.tool_pitch)
        valve = np.asarray(self.sim.tool_velocity_to_valve(v_xz, pitch_rate=pitch_rate), dtype=np.float64)
        s = self.sim.step(valve)
        self._steps += 1
        if bool(s.diverged) or not self._finite(s):
            assert self._last_obs is not None
            self._ended = True
            terms = self.reward_fn.diverged_terms()
            info = self._info(self._last_step, terms, True, valve, static)
            return {k: v.copy() for k, v in self._last_obs.items()}, float(sum(terms.values())), False, True, info
        self._last_step = s
        removed = float(s.removed_volume)
        outside = self._outside(s.tool_position)
        fn = normal_force(s.wrench_true_base)
        terms = self.reward_fn.terms(fn, self._setpoint, bool(s.contact), removed - self._last_removed, outside)
        if static:
            terms["reward_force_error"] = 0.0
        self._last_removed = removed
        obs = self._observation(s)
        self._last_obs = {k: v.copy() for k, v in obs.items()}
        terminated = (outside and self.terminate_outside_workspace) or (
            self.terminate_over_limit and fn > self.force_limit
        )
        truncated = self._steps >= self._max_steps
        self._ended = terminated or truncated
        info = self._info(s, terms, False, valve, static)
        return obs, float(sum(terms.values())), bool(terminated), bool(truncated), info

    def render(self):
        """An (height, width, 3) uint8 frame (``render_mode="rgb_array"``), drawn exactly as ``Grinding-v0`` draws
        its simulator; None without ``render_mode``."""
        return GrindingEnv.render(self)

    def close(self):
        """Release the renderer."""
        GrindingEnv.close(self)
