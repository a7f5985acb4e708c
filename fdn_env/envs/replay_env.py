"""``fdn_env/GrindingReplay-v0``: recorded episodes replayed through the ``Grinding-v0`` interface.

Each ``reset`` opens one episode record and each ``step`` returns its next 100 Hz row, with the same
observation layout (:mod:`fdn_env.envs.spaces`), action space, reward terms and ``info`` keys as the simulated
env; the episode is truncated at the end of the record. Actions are validated (NaN/Inf raise ``ValueError``)
and then ignored: the recording does not react.

``render_mode="rgb_array"`` gives a kinematic replay: the recorded joint angles posed on the simulator's arm
model (the block drawn uncut).

Sources (``source=``): an episode file, a dataset directory, an FDN authors' npy layout root (see
:mod:`fdn_env.authors_layout`) or a list of :class:`estimator.episodes.Episode`.

Fields a record may lack are filled with documented, NaN-free defaults:

=================  =====================================================================================
field              taken from, in order
=================  =====================================================================================
``qvel``           ``extras["qvel"]``, ``extras["qvel_true"]``, else the causal Savitzky-Golay derivative
                   of ``q`` (window 31, cubic; ``estimator.signal.causal_savgol_derivatives``)
``dp``             ``u`` (zeros for authors' data without ``npy_jtorque6``)
``tool_position``  ``extras["tool_position"]``, else zeros (and never "outside the workspace")
``depth``          ``extras["depth"]``, else 0 with ``depth_error`` = 0 (unknown, not penalised)
``wrench``         ``extras["wrench_true_base"]``, else the raw reading rotated into the base frame with
                   the mean over ``metadata["static_window_s"]`` removed
``contact``        ``extras["contact"]``, else False
``removed_volume`` ``extras["removed_volume"]``, else 0
=================  =====================================================================================
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from estimator.episodes import Episode
from fdn_env.envs.reward import REWARD_TERMS, GrindingReward
from fdn_env.envs.spaces import N_JOINTS, ObservationBuilder, make_action_space, validate_action
from fdn_env.episode_sources import open_episodes

__all__ = ["ReplayEnv", "ReplayTables", "replay_tables"]


@dataclass
class ReplayTables:
    """Per-row arrays of one episode, precomputed at ``reset`` (N rows)."""

    name: str
    session: str
    t: np.ndarray  # (N,) s
    obs: np.ndarray  # (N, obs_dim) float32
    wrench: np.ndarray  # (N, 6) base frame, N / Nm
    ft_raw: np.ndarray  # (N, 6) sensor frame
    ft_base: np.ndarray  # (N, 6) raw reading rotated into the base frame (not offset-free)
    removed_volume: np.ndarray  # (N,) m^3
    contact: np.ndarray  # (N,) bool
    depth: np.ndarray  # (N,) m
    tool_position: np.ndarray  # (N, 3) m
    rewards: dict[str, np.ndarray]  # term -> (N,), entry k is the reward of the step that reaches row k


def _raw_base_frame(episode: Episode) -> np.ndarray:
    """The raw reading rotated into the base frame (``info["ft_base"]``, not offset-free); (N, 6) N / Nm."""
    from estimator.signal import wrench_sensor_to_base

    return wrench_sensor_to_base(episode.wrench_raw, episode.sensor_rotation)


def _base_frame_wrench(episode: Episode) -> np.ndarray:
    """Raw sensor-frame wrench rotated into the base frame, static-window mean removed; (N, 6) N / Nm.

    Records flagged ``metadata["wrench_denoised"]`` (authors' layout: already offset-free) are only rotated.
    """
    from estimator.signal import remove_static_offset, wrench_sensor_to_base

    wrench = wrench_sensor_to_base(episode.wrench_raw, episode.sensor_rotation)
    if episode.metadata.get("wrench_denoised"):
        return wrench
    return remove_static_offset(wrench, episode.t, episode.metadata["static_window_s"])


def replay_tables(
    episode: Episode,
    builder: ObservationBuilder,
    reward: GrindingReward,
    target_depth: float,
    workspace_low: np.ndarray,
    workspace_high: np.ndarray,
) -> ReplayTables:
    """Compute the observation, info and reward rows of ``episode`` (see the module docstring for defaults)."""
    if episode.n_joints != N_JOINTS:
        raise ValueError(f"episode {episode.name!r}: replay needs {N_JOINTS} joints, the record has {episode.n_joints}")
    n = episode.n_samples
    extras = episode.extras
    if "qvel" in extras:
        qvel = np.asarray(extras["qvel"], dtype=np.float64)
    elif "qvel_true" in extras:
        qvel = np.asarray(extras["qvel_true"], dtype=np.float64)
    else:
        from estimator.signal import causal_savgol_derivatives

        qvel, _ = causal_savgol_derivatives(episode.q, episode.sampling_rate_hz)
    tool_known = "tool_position" in extras
    tool = np.asarray(extras["tool_position"], dtype=np.float64) if tool_known else np.zeros((n, 3))
    if "depth" in extras:
        depth = np.asarray(extras["depth"], dtype=np.float64).reshape(n)
        depth_error = target_depth - depth
    else:
        depth = np.zeros(n)
        depth_error = np.zeros(n)
    if "wrench_true_base" in extras:
        wrench = np.asarray(extras["wrench_true_base"], dtype=np.float64)
    else:
        wrench = _base_frame_wrench(episode)
    contact = np.asarray(extras["contact"]).reshape(n).astype(bool) if "contact" in extras else np.zeros(n, bool)
    removed = (
        np.asarray(extras["removed_volume"], dtype=np.float64).reshape(n) if "removed_volume" in extras else np.zeros(n)
    )
    obs = builder.build_batch(episode.q, qvel, episode.u, tool, depth_error)
    outside = np.zeros(n, bool)
    if tool_known:
        outside = np.any((tool < workspace_low) | (tool > workspace_high), axis=1)
    removed_delta = np.diff(removed, prepend=removed[0])
    rewards = reward.terms_batch(removed_delta, depth_error, contact, np.linalg.norm(wrench[:, :3], axis=1), outside)
    return ReplayTables(
        name=episode.name,
        session=str(episode.metadata.get("session", "unknown")),
        t=np.asarray(episode.t, dtype=np.float64),
        obs=obs,
        wrench=wrench,
        ft_raw=np.asarray(episode.wrench_raw, dtype=np.float64),
        ft_base=_raw_base_frame(episode),
        removed_volume=removed,
        contact=contact,
        depth=depth,
        tool_position=tool,
        rewards=rewards,
    )


class ReplayEnv(gym.Env):
    """Replays recorded episodes with the observation, action and info interface of ``Grinding-v0``.

    Args:
        source: what to replay (see the module docstring); None = the shipped 25 s simulated sample episode
            (:data:`fdn_env.sample_data.SAMPLE_EPISODE`, regenerated by ``python -m fdn_env.sample_data``).
        action_mode: ``"tool_velocity"`` ((2,) in [-1, 1]) or ``"valve"`` ((3,)); the action is only validated.
        episode_order: ``"random"`` (drawn with the env's seeded RNG at each reset) or ``"sequential"``.
        target_depth: target cut depth, m, for ``depth_error`` and the depth reward; None = the record's
            ``metadata["d_z_plan_m"]`` (simulated episodes), else 0.013 [0.013].
        workspace_low, workspace_high: (3,) corners of the workspace box in the base frame, m; None (default):
            no workspace penalty (a record has no block geometry to derive the box from).
        removal_weight, depth_weight, force_limit, force_weight, workspace_weight: reward parameters, see
            :class:`fdn_env.envs.reward.GrindingReward` (same defaults as ``Grinding-v0``).
        render_mode: None or ``"rgb_array"``: a kinematic replay — the recorded joint angles posed on the
            simulator's arm model (``fdn_env.arm_model``; the block is drawn uncut), rendered offscreen
            (``MUJOCO_GL=egl`` on headless machines).
        width, height: rendered frame size in pixels [480, 360].

    Reset options: ``episode`` (index or name), ``start`` (first row, default 0), ``target_depth`` (m).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        source: str | os.PathLike[str] | Episode | Sequence[Episode] | None = None,
        action_mode: str = "tool_velocity",
        episode_order: str = "random",
        target_depth: float | None = 0.013,
        workspace_low: Sequence[float] | None = None,
        workspace_high: Sequence[float] | None = None,
        removal_weight: float = GrindingReward.removal_weight,
        depth_weight: float = GrindingReward.depth_weight,
        force_limit: float = GrindingReward.force_limit,
        force_weight: float = GrindingReward.force_weight,
        workspace_weight: float = GrindingReward.workspace_weight,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
    ):
        if source is None:  # the shipped sample episode (fdn_env.sample_data), so the id is makeable with defaults
            from fdn_env.sample_data import SAMPLE_EPISODE

            source = SAMPLE_EPISODE
        if episode_order not in ("random", "sequential"):
            raise ValueError(f"episode_order must be 'random' or 'sequential', got {episode_order!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.episodes = open_episodes(source)
        self.action_mode = action_mode
        self.action_space = make_action_space(action_mode)
        self._builder = ObservationBuilder()
        self.observation_space = self._builder.space
        self.episode_order = episode_order
        self.target_depth = None if target_depth is None else float(target_depth)
        self.workspace_low = np.full(3, -np.inf) if workspace_low is None else np.asarray(workspace_low, float)
        self.workspace_high = np.full(3, np.inf) if workspace_high is None else np.asarray(workspace_high, float)
        self.reward_fn = GrindingReward(removal_weight, depth_weight, force_limit, force_weight, workspace_weight)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self._render_model: Any = None
        self._render_data: Any = None
        self._renderer: Any = None
        self.dt = 0.01
        self._tables: ReplayTables | None = None
        self._cache_key: tuple[int, float] | None = None
        self._row = 0
        self._next_sequential = 0

    # ------------------------------------------------------------------------------------------------------
    def _select(self, options: dict[str, Any]) -> int:
        choice = options.get("episode")
        if choice is None:
            if self.episode_order == "random":
                return int(self.np_random.integers(len(self.episodes)))
            index = self._next_sequential % len(self.episodes)
            self._next_sequential += 1
            return index
        if isinstance(choice, str):
            names = self.episodes.names
            if choice not in names:
                raise ValueError(f"reset option episode={choice!r}: no such episode; have {names}")
            return names.index(choice)
        index = int(choice)
        if not -len(self.episodes) <= index < len(self.episodes):
            raise ValueError(f"reset option episode={index} out of range for {len(self.episodes)} episodes")
        return index % len(self.episodes)

    def _info(self, k: int) -> dict[str, Any]:
        tab = self._tables
        assert tab is not None
        info: dict[str, Any] = {
            "t": float(tab.t[k]),
            "wrench": tab.wrench[k].copy(),
            "ft_raw": tab.ft_raw[k].copy(),
            "ft_base": tab.ft_base[k].copy(),
            "removed_volume": float(tab.removed_volume[k]),
            "contact": bool(tab.contact[k]),
            "depth": float(tab.depth[k]),
            "tool_position": tab.tool_position[k].copy(),
            "diverged": False,
            "session": tab.session,
            "episode": tab.name,
            "row": k,
        }
        for term in REWARD_TERMS:
            info[term] = float(tab.rewards[term][k]) if k > 0 else 0.0
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Open an episode (option ``episode``) at row ``start``; returns ``(obs, info)``."""
        super().reset(seed=seed)
        options = dict(options or {})
        index = self._select(options)
        target = options.get("target_depth", self.target_depth)
        if self._cache_key != (index, target):
            episode = self.episodes[index]
            depth = float(episode.metadata.get("d_z_plan_m", 0.013)) if target is None else float(target)
            self._tables = replay_tables(
                episode, self._builder, self.reward_fn, depth, self.workspace_low, self.workspace_high
            )
            self._cache_key = (index, target)
        n_rows = self._tables.obs.shape[0]
        start = int(options.get("start", 0))
        if not 0 <= start < n_rows - 1:
            raise ValueError(
                f"reset option start={start} must be in [0, {n_rows - 2}] for episode {self._tables.name!r}"
            )
        self._row = start
        return self._tables.obs[start].copy(), self._info(start)

    def step(self, action):
        """Validate ``action`` (ignored), advance one recorded row; truncated at the end of the record."""
        if self._tables is None:
            raise RuntimeError("call reset() before step()")
        validate_action(action, self.action_space)
        n_rows = self._tables.obs.shape[0]
        if self._row >= n_rows - 1:
            raise RuntimeError(f"episode {self._tables.name!r} has ended (row {self._row}); call reset()")
        self._row += 1
        k = self._row
        info = self._info(k)
        reward = float(sum(info[term] for term in REWARD_TERMS))
        truncated = k >= n_rows - 1
        return self._tables.obs[k].copy(), reward, False, truncated, info

    def render(self):
        """An (height, width, 3) uint8 frame: the current row's joint angles on the arm model; None without a mode."""
        if self.render_mode is None or self._tables is None:
            return None
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        from fdn_env.arm_model import build_model

        if self._renderer is None:
            self._render_model = build_model()
            self._render_data = mujoco.MjData(self._render_model)
            self._renderer = mujoco.Renderer(self._render_model, height=self.height, width=self.width)
        model, data = self._render_model, self._render_data
        data.qpos[:6] = self._tables.obs[self._row, :6]
        mujoco.mj_forward(model, data)
        names = [model.camera(i).name for i in range(model.ncam)]
        self._renderer.update_scene(data, camera="side" if "side" in names else -1)
        return self._renderer.render().copy()

    def close(self):
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        """Picklable state (``pickle``, ``copy.deepcopy``): the renderer and its arm model are dropped (made on use)."""
        state = self.__dict__.copy()
        state.update(_renderer=None, _render_model=None, _render_data=None)
        return state
