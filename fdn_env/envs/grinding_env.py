"""``fdn_env/Grinding-v0``: the simulated hydraulic arm grinding a gypsum block (task layer over the physics).

The physics (MuJoCo arm, hydraulics, grinding, sensors) lives in :class:`fdn_env.sim.GrindingSimulator`; this
module is the task: observation, action mapping, reward, termination, episode length and rendering.

* **Observation** (:mod:`fdn_env.envs.spaces`): proprioception and task state only, no wrench, float32 (22,):
  ``q`` (6, rad), ``qvel`` (6, rad/s), ``dp`` (6, Pa), ``tool_position`` (3, m), ``depth_error`` (1, m). A new array
  on every call; non-finite values never appear (after a physics divergence the last valid observation is returned).
* **Action** (``action_mode``): ``"tool_velocity"`` (default) — (2,) in [-1, 1], the drum's commanded x and z
  velocity ``action * max_tool_speed`` m/s, turned into J2–J4 valve commands by the simulator's inverse kinematics
  and joint-velocity loop; ``"valve"`` — (3,) in [-1, 1], the J2, J3, J4 spool commands directly. Out-of-range
  actions are clipped to [-1, 1]; NaN/Inf raise ``ValueError``. With ``operator=True`` the scripted operator
  drives and the action (still validated) is ignored — the data-generation mode.
* **Reward** (:mod:`fdn_env.envs.reward`): material removal, depth tracking in contact, contact force above
  ``force_limit`` and leaving the workspace; each term in ``info``.
* **Termination**: the drum centre leaves the workspace box (``terminate_outside_workspace``). **Truncation**: the
  episode length is reached, or the physics diverges (then ``info["diverged"] = True`` and the step's reward is
  ``-divergence_penalty``).
* **info**: ``wrench`` — true wrench at the sensor in the base frame (N, Nm); ``ft_raw`` — the simulated F/T
  reading (sensor frame, with noise/bias/filtering); ``ft_base`` — that reading rotated into the base frame
  (``R @ f``, ``R @ m``; not offset-free: what :class:`estimator.sources.SensorSource` consumes);
  ``removed_volume`` (m³), ``contact``, ``depth`` (m), ``tool_position`` (m), ``diverged``, ``t`` (s), the reward
  terms, ``session`` and ``valve_command``.

Reset options: ``session`` ("soft" | "stiff" | "random"), ``episode_seconds`` (s; None = the operator's plan),
``operator`` (bool), ``warmup_seconds`` (s the operator drives before the episode starts), ``engage_seconds``
(the contact start's limit, s; 0 = none), ``target_depth`` (m) and ``sim_params`` (dict passed to
``GrindingSimulator.reset``). By default an episode begins with the picks in the cut (the contact start feeds the
drum into the slot's end wall inside ``reset``; ``info["t"]`` then starts at the time that took, ~0.3–0.5 s).
The same seed gives a bitwise-identical episode, and every reset restores the block.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering unless the user chose a backend

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from fdn_env.envs.reward import REWARD_TERMS, GrindingReward  # noqa: E402
from fdn_env.envs.spaces import ObservationBuilder, make_action_space, validate_action  # noqa: E402
from fdn_env.sim import GrindingSimulator  # noqa: E402

__all__ = ["GrindingEnv"]

SESSIONS = ("soft", "stiff")
_RESET_OPTIONS = frozenset(
    {"session", "episode_seconds", "operator", "warmup_seconds", "engage_seconds", "target_depth", "sim_params"}
)


def _default_workspace(sim: Any) -> tuple[list[float], list[float]]:
    """Workspace box around the block of ``sim`` (see ``GrindingEnv``), base frame, m."""
    g = getattr(sim, "geometry", None)
    if g is None:  # a stand-in simulator without geometry
        return [-10.0, -10.0, -10.0], [10.0, 10.0, 10.0]
    return [g.block_x0 - 0.3, -0.3, g.block_top], [g.block_x1 + 0.3, 0.3, g.block_top + 0.5]


def _new_operator(sim: GrindingSimulator) -> Any:
    """The scripted operator of the simulator's current episode, seeded by its session parameters."""
    from fdn_env.operator import ScriptedOperator

    params = sim.session_params
    rng = np.random.default_rng(params.operator_seed)
    return ScriptedOperator(params, rng, surface_z=sim.surface_height, drum_radius=params.tool.radius)


class GrindingEnv(gym.Env):
    """The hydraulic grinding arm as a Gymnasium env (see the module docstring).

    Args:
        session: block/feed session, ``"soft"``, ``"stiff"`` or ``"random"`` (drawn per reset) ["soft"].
        episode_seconds: episode length in s; None = the scripted operator's plan length (needs ``operator``) [20.0].
        action_mode: ``"tool_velocity"`` or ``"valve"`` ["tool_velocity"].
        max_tool_speed: drum speed in m/s for a tool-velocity action of magnitude 1 [0.01].
        operator: the scripted operator drives (the action is ignored) [False].
        warmup_seconds: operator-driven time run inside ``reset`` before the episode starts, s [0.0].
        engage_seconds: contact start (RL-ready): in a slot start without the operator, ``reset`` feeds the drum
            toward the slot's end wall at ``engage_speed`` until the picks touch it, plus 0.2 s, at most this long,
            so the episode begins in the cut (0 = start clear of the wall, 0–0.3 mm plus the servo's drift) [2.0].
        engage_speed: feed speed of the contact start, m/s (at most ``max_tool_speed``) [0.002].
        target_depth: target cut depth below the original block surface, m; None = the episode plan's ``d_z``
            (11-14.5 mm) [0.013].
        workspace_low, workspace_high: (3,) corners of the allowed drum-centre box, base frame, m; None derives
            them from the block: x within 0.3 m of the block's ends, |y| <= 0.3 m, z from the original surface
            (the drum a full radius deep) to 0.5 m above it.
        terminate_outside_workspace: end the episode (terminated) when the drum leaves the box [True].
        removal_weight, depth_weight, force_limit, force_weight, workspace_weight, divergence_penalty: reward
            parameters, see :class:`fdn_env.envs.reward.GrindingReward` [10.0, 0.01, 400.0 N, 1.0, 1.0, 100.0].
        sim_config: configuration passed to :class:`fdn_env.sim.GrindingSimulator` [None].
        sim_params: default episode overrides for ``GrindingSimulator.reset(params=...)`` (keys of
            ``fdn_env.sessions.OVERRIDE_KEYS``, e.g. ``{"start": "slot"}``) [None]. Unless it sets ``seconds``, the
            simulator plans an episode of ``warmup_seconds + episode_seconds`` (below 120 s the drum starts inside
            a slot, in contact within 1-2 s).
        render_mode: None or ``"rgb_array"`` (offscreen; ``MUJOCO_GL=egl`` on headless machines).
        width, height: rendered frame size in pixels [480, 360].
        camera: MuJoCo camera name or id for rendering; None = the model's "side" camera (else the free camera).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        session: str = "soft",
        episode_seconds: float | None = 20.0,
        action_mode: str = "tool_velocity",
        max_tool_speed: float = 0.01,
        operator: bool = False,
        warmup_seconds: float = 0.0,
        engage_seconds: float = 2.0,
        engage_speed: float = 0.002,
        target_depth: float | None = 0.013,
        workspace_low: Sequence[float] | None = None,
        workspace_high: Sequence[float] | None = None,
        terminate_outside_workspace: bool = True,
        removal_weight: float = GrindingReward.removal_weight,
        depth_weight: float = GrindingReward.depth_weight,
        force_limit: float = GrindingReward.force_limit,
        force_weight: float = GrindingReward.force_weight,
        workspace_weight: float = GrindingReward.workspace_weight,
        divergence_penalty: float = GrindingReward.divergence_penalty,
        sim_config: dict[str, Any] | None = None,
        sim_params: dict[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        camera: str | int | None = None,
    ):
        if session not in (*SESSIONS, "random"):
            raise ValueError(f"session must be 'soft', 'stiff' or 'random', got {session!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if not max_tool_speed > 0:
            raise ValueError(f"max_tool_speed must be > 0 m/s, got {max_tool_speed!r}")
        self.session = session
        self.episode_seconds = episode_seconds
        self.action_mode = action_mode
        self.action_space = make_action_space(action_mode)
        self._builder = ObservationBuilder()
        self.observation_space = self._builder.space
        self.max_tool_speed = float(max_tool_speed)
        self.operator = bool(operator)
        self.warmup_seconds = float(warmup_seconds)
        if not (math.isfinite(engage_seconds) and engage_seconds >= 0):
            raise ValueError(f"engage_seconds must be finite and >= 0 s, got {engage_seconds!r}")
        if not (math.isfinite(engage_speed) and 0 < engage_speed <= max_tool_speed):
            raise ValueError(f"engage_speed must be in (0, max_tool_speed = {max_tool_speed}] m/s, "
                             f"got {engage_speed!r}")
        self.engage_seconds = float(engage_seconds)
        self.engage_speed = float(engage_speed)
        self.target_depth = None if target_depth is None else float(target_depth)
        self.terminate_outside_workspace = bool(terminate_outside_workspace)
        self.reward_fn = GrindingReward(removal_weight, depth_weight, force_limit, force_weight, workspace_weight,
                                        divergence_penalty)
        self.sim_params = dict(sim_params or {})
        self.sim = GrindingSimulator(sim_config)
        default_low, default_high = _default_workspace(self.sim)
        self.workspace_low = np.asarray(default_low if workspace_low is None else workspace_low, dtype=np.float64)
        self.workspace_high = np.asarray(default_high if workspace_high is None else workspace_high, dtype=np.float64)
        if self.workspace_low.shape != (3,) or self.workspace_high.shape != (3,):
            raise ValueError(
                f"workspace_low/high must have shape (3,), got {self.workspace_low.shape}, {self.workspace_high.shape}"
            )
        if not np.all(self.workspace_low < self.workspace_high):
            raise ValueError(f"workspace_low {self.workspace_low} must be below workspace_high {self.workspace_high}")
        self._workspace_bounds = (self.workspace_low.tolist(), self.workspace_high.tolist())
        self.dt = float(self.sim.dt)
        self.render_mode = render_mode
        self.width, self.height, self.camera = int(width), int(height), camera
        self._renderer = None
        # per-episode state
        self._operator: Any = None
        self._last_step: Any = None
        self._operator_acting = self.operator
        self._episode_target_depth = 0.013
        self._session_now = "soft"
        self._max_steps = 0
        self._until_operator_done = False
        self._steps = 0
        self._last_obs: np.ndarray | None = None
        self._last_removed = 0.0
        self._ended = True

    # ------------------------------------------------------------------------------------------------------
    def _observation(self, s: Any) -> np.ndarray:
        return self._builder.build(s.q, s.qvel, s.dp, s.tool_position, self._episode_target_depth - s.depth)

    def _outside(self, tool_position: np.ndarray) -> bool:
        x, y, z = tool_position.tolist()
        lo, hi = self._workspace_bounds
        return not (lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2])

    @property
    def u_kind(self) -> str:
        """What the ``dp`` observation (an estimator's ``u``) is: ``"differential_pressure_pa"`` or
        ``"load_pressure_pa"`` (``sim_config={"actuation_signal": "load"}``)."""
        return self.sim.u_kind

    @staticmethod
    def _finite(s: Any) -> bool:
        """True when every reading of ``s`` is finite (one reduction over all channels)."""
        total = (sum(s.q.tolist()) + sum(s.qvel.tolist()) + sum(s.dp.tolist()) + sum(s.tool_position.tolist())
                 + sum(s.wrench_true_base.tolist()) + sum(s.ft_raw.tolist()) + float(s.depth)
                 + float(s.removed_volume))
        return math.isfinite(total)

    def _info(self, s: Any, terms: dict[str, float], diverged: bool, valve: np.ndarray) -> dict[str, Any]:
        rot = np.asarray(s.sensor_rotation, dtype=np.float64)
        ft = np.array(s.ft_raw, dtype=np.float64)
        info: dict[str, Any] = {
            "t": float(s.t),
            "wrench": np.array(s.wrench_true_base, dtype=np.float64),
            "ft_raw": ft,
            "ft_base": np.concatenate((rot @ ft[:3], rot @ ft[3:])),
            "removed_volume": float(s.removed_volume),
            "contact": bool(s.contact),
            "depth": float(s.depth),
            "tool_position": np.array(s.tool_position, dtype=np.float64),
            "diverged": bool(diverged),
            "session": self._session_now,
            "valve_command": np.array(valve, dtype=np.float64),
        }
        info.update(terms)
        return info

    #: feed time kept up after the picks first touch the slot wall in :meth:`_engage`, s (loads the cut)
    ENGAGE_DWELL_S = 0.2

    def _reset_tick(self, valve: np.ndarray, stage: str) -> Any:
        """One tick simulated inside ``reset`` (warm-up, contact start); a divergence there is an error."""
        s = self.sim.step(valve)
        self._last_step = s
        if s.diverged or not self._finite(s):
            raise RuntimeError(f"physics diverged during the {stage} (session {self._session_now})")
        return s

    def _engage(self, s: Any, valve: np.ndarray, max_seconds: float) -> tuple[Any, np.ndarray]:
        """Contact start: feed the drum toward the slot's end wall at ``engage_speed`` until the picks touch it
        (then ``ENGAGE_DWELL_S`` more), at most ``max_seconds``; the episode begins in the cut (RL-ready).
        Returns the last sample and valve command."""
        dwell = int(round(self.ENGAGE_DWELL_S / self.dt))
        touched = None
        for k in range(int(round(max_seconds / self.dt))):
            if touched is not None and k - touched >= dwell:
                break
            valve = self.sim.tool_velocity_to_valve(np.array([-self.engage_speed, 0.0]))
            s = self._reset_tick(valve, "contact start")
            if touched is None and s.contact:
                touched = k
        return s, valve

    def _operator_valve(self) -> np.ndarray:
        """Valve command of the scripted operator for the current tick (3,)."""
        if self._operator is None:
            self._operator = _new_operator(self.sim)
        v_xz, pitch_rate = self._operator.command(self._last_step)
        return np.asarray(self.sim.tool_velocity_to_valve(v_xz, pitch_rate=pitch_rate), dtype=np.float64)

    # ------------------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode (see the module docstring for ``options``); returns ``(obs, info)``."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - _RESET_OPTIONS
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; accepted: {sorted(_RESET_OPTIONS)}")
        session = options.get("session", self.session)
        if session == "random":
            session = SESSIONS[int(self.np_random.integers(len(SESSIONS)))]
        if session not in SESSIONS:
            raise ValueError(f"reset option session must be 'soft', 'stiff' or 'random', got {session!r}")
        self._session_now = session
        self._operator_acting = bool(options.get("operator", self.operator))
        warmup = float(options.get("warmup_seconds", self.warmup_seconds))
        seconds = options.get("episode_seconds", self.episode_seconds)
        if seconds is not None and not float(seconds) > 0:
            raise ValueError(f"episode_seconds must be > 0 or None, got {seconds!r}")
        params = {**self.sim_params, **dict(options.get("sim_params") or {})}
        if seconds is not None and "seconds" not in params:
            params["seconds"] = warmup + float(seconds)
        sim_seed = int(self.np_random.integers(2**31 - 1))
        s = self.sim.reset(seed=sim_seed, session=session, params=params)
        target = options.get("target_depth", self.target_depth)
        self._episode_target_depth = float(self.sim.session_params.plan.d_z if target is None else target)
        self._last_step = s
        self._operator = None  # built on first use, for this episode's session parameters
        valve = np.zeros(3)
        for _ in range(int(round(warmup / self.dt))):
            valve = self._operator_valve()
            s = self._reset_tick(valve, f"{warmup} s warm-up (seed {seed})")
        engage = float(options.get("engage_seconds", self.engage_seconds))
        plan = getattr(getattr(self.sim, "session_params", None), "plan", None)  # None for a stand-in simulator
        if engage > 0 and not self._operator_acting and getattr(plan, "start", None) == "slot":
            s, valve = self._engage(s, valve, engage)
        self._until_operator_done = seconds is None and self._operator_acting
        if seconds is None:
            # the plan's length; an operator-driven episode ends when the operator is done (pauses included)
            nominal = self.sim.session_params.plan.nominal_duration_s()
            seconds = 2.0 * nominal if self._operator_acting else nominal - warmup
        self._max_steps = max(int(round(float(seconds) / self.dt)), 1)
        self._steps = 0
        self._last_removed = float(s.removed_volume)
        self._ended = False
        obs = self._observation(s)
        self._last_obs = obs.copy()
        return obs, self._info(s, dict.fromkeys(REWARD_TERMS, 0.0), False, valve)

    def step(self, action):
        """Apply ``action`` for one 10 ms tick; returns ``(obs, reward, terminated, truncated, info)``."""
        if self._ended:
            raise RuntimeError("the episode has ended (or reset() was not called); call reset()")
        a = validate_action(action, self.action_space)
        if self._operator_acting:
            valve = self._operator_valve()
        elif self.action_mode == "tool_velocity":
            valve = np.asarray(self.sim.tool_velocity_to_valve(a * self.max_tool_speed), dtype=np.float64)
        else:
            valve = a
        s = self.sim.step(valve)
        self._steps += 1
        diverged = bool(s.diverged) or not self._finite(s)
        if diverged:
            assert self._last_obs is not None
            self._ended = True
            terms = self.reward_fn.diverged_terms()
            info = self._info(self._last_step, terms, True, valve)
            return self._last_obs.copy(), float(sum(terms.values())), False, True, info
        self._last_step = s
        removed = float(s.removed_volume)
        outside = self._outside(np.asarray(s.tool_position))
        fx, fy, fz = s.wrench_true_base[:3].tolist()
        terms = self.reward_fn.terms(
            removed - self._last_removed,
            self._episode_target_depth - float(s.depth),
            bool(s.contact),
            math.sqrt(fx * fx + fy * fy + fz * fz),
            outside,
        )
        self._last_removed = removed
        obs = self._observation(s)
        self._last_obs = obs.copy()
        terminated = outside and self.terminate_outside_workspace
        truncated = self._steps >= self._max_steps or (
            self._until_operator_done and self._operator is not None and self._operator.done
        )
        self._ended = terminated or truncated
        return obs, float(sum(terms.values())), terminated, truncated, self._info(s, terms, False, valve)

    # ------------------------------------------------------------------------------------------------------
    def render(self):
        """An (height, width, 3) uint8 frame of the current state (cut block shown); None without ``render_mode``."""
        if self.render_mode is None:
            return None
        import mujoco

        model = self.sim.model
        if self._renderer is None:
            self._renderer = mujoco.Renderer(model, height=self.height, width=self.width)
        hfield_id = self.sim.sync_visual_hfield()
        # re-upload the cut surface (MuJoCo's classic Renderer keeps its GL and MjrContext private)
        gl_context = getattr(self._renderer, "_gl_context", None)
        mjr_context = getattr(self._renderer, "_mjr_context", None)
        if mjr_context is not None:
            if gl_context is not None:
                gl_context.make_current()
            mujoco.mjr_uploadHField(model, mjr_context, hfield_id)
        camera = self.camera
        if camera is None:
            names = [model.camera(i).name for i in range(model.ncam)]
            camera = "side" if "side" in names else -1
        self._renderer.update_scene(self.sim.data, camera=camera)
        return self._renderer.render().copy()

    def close(self):
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        """Picklable state (``pickle``, ``copy.deepcopy``): the renderer (a GL context) is dropped, made on demand."""
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
