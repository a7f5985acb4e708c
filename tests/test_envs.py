"""Tests for fdn_env/Grinding-v0 (fdn_env/envs/grinding_env.py): API, checkers, determinism, reset, divergence."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from dataclasses import dataclass, field, replace

import gymnasium as gym
import numpy as np
import pytest
from conftest import egl_available

import fdn_env  # noqa: F401  (registers the envs)
import fdn_env.envs.grinding_env as grinding_env
from fdn_env.envs.grinding_env import GrindingEnv
from fdn_env.envs.reward import REWARD_TERMS
from fdn_env.envs.spaces import INFO_KEYS, OBSERVATION_SLICES

SHORT = 0.3  # s: short episodes keep the file fast


def _rollout(env: gym.Env, seed: int, actions: np.ndarray, options: dict | None = None):
    obs, info = env.reset(seed=seed, options=options)
    observations, infos = [obs], [info]
    for a in actions:
        obs, _, terminated, truncated, info = env.step(a)
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), infos


def test_spaces_and_info_keys():
    env = GrindingEnv(episode_seconds=SHORT)
    assert env.observation_space.shape == (22,) and env.observation_space.dtype == np.float32
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(INFO_KEYS) <= set(info)
    assert info["wrench"].shape == (6,) and info["ft_raw"].shape == (6,)
    obs2, reward, terminated, truncated, info2 = env.step(np.zeros(2, np.float32))
    assert env.observation_space.contains(obs2)
    assert not np.shares_memory(obs, obs2)
    assert not np.shares_memory(info["wrench"], info2["wrench"])
    assert reward == pytest.approx(sum(info2[k] for k in REWARD_TERMS))
    assert info2["t"] == pytest.approx(info["t"] + 0.01)
    # proprioception only: the observation does not contain the wrench
    for value in info2["wrench"][np.abs(info2["wrench"]) > 1.0]:
        assert not np.any(np.isclose(obs2, value, rtol=1e-6))


def test_episode_length_and_truncation():
    env = GrindingEnv(episode_seconds=SHORT)
    env.reset(seed=1)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated
        steps += 1
    assert steps == round(SHORT / 0.01) and not info["diverged"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    env.reset(seed=1, options={"episode_seconds": 0.05})
    assert [env.step(np.zeros(2))[3] for _ in range(5)] == [False] * 4 + [True]


def test_same_seed_gives_a_bitwise_identical_episode_and_reset_restores_the_block():
    # operator-driven from 3 s into a slot-start episode: the drum is cutting during the compared window
    actions = np.random.default_rng(0).uniform(-1, 1, (100, 2)).astype(np.float32)
    options = {"operator": True, "warmup_seconds": 3.0}
    env_a, env_b = GrindingEnv(episode_seconds=1.0), GrindingEnv(episode_seconds=1.0)
    obs_a, infos_a = _rollout(env_a, 3, actions, options)
    obs_b, infos_b = _rollout(env_b, 3, actions, options)
    assert max(np.abs(i["wrench"]).max() for i in infos_a) > 10.0  # cutting forces present
    np.testing.assert_array_equal(obs_a, obs_b)
    for ia, ib in zip(infos_a, infos_b, strict=True):
        np.testing.assert_array_equal(ia["wrench"], ib["wrench"])
        np.testing.assert_array_equal(ia["ft_raw"], ib["ft_raw"])
    # the same env, re-seeded after an episode, replays it exactly (block, hydraulics, sensors restored)
    obs_c, infos_c = _rollout(env_a, 3, actions, options)
    np.testing.assert_array_equal(obs_a, obs_c)
    assert infos_c[-1]["removed_volume"] == infos_a[-1]["removed_volume"]
    obs_d, _ = _rollout(env_a, 4, actions, options)
    assert not np.array_equal(obs_a, obs_d)


def test_reset_restores_the_cut_block():
    env = GrindingEnv(episode_seconds=4.0, operator=True)  # slot start: cutting begins after ~2-3 s
    options = {"sim_params": {"start": "slot"}}
    _, info0 = env.reset(seed=3, options=options)
    removed0 = info0["removed_volume"]
    heights0 = env.unwrapped.sim.block_height_map()
    info = info0
    for _ in range(400):
        _, _, _, truncated, info = env.step(np.zeros(2))
        if truncated:
            break
    assert info["removed_volume"] > removed0  # material was cut
    assert np.any(env.unwrapped.sim.block_height_map() < heights0)
    _, info_again = env.reset(seed=3, options=options)
    assert info_again["removed_volume"] == removed0
    np.testing.assert_array_equal(env.unwrapped.sim.block_height_map(), heights0)
    np.testing.assert_array_equal(info_again["wrench"], info0["wrench"])


def test_actions_are_clipped_and_nan_raises():
    big = np.tile(np.array([[5.0, -7.0]], np.float32), (10, 1))
    unit = np.clip(big, -1.0, 1.0)
    obs_big, _ = _rollout(GrindingEnv(episode_seconds=SHORT), 2, big)
    obs_unit, _ = _rollout(GrindingEnv(episode_seconds=SHORT), 2, unit)
    np.testing.assert_array_equal(obs_big, obs_unit)
    env = GrindingEnv(episode_seconds=SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0], np.float32))
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([0.0, np.inf], np.float32))


def test_operator_mode_ignores_the_action():
    rng = np.random.default_rng(1)
    a1 = rng.uniform(-1, 1, (30, 2)).astype(np.float32)
    obs1, _ = _rollout(GrindingEnv(episode_seconds=SHORT, operator=True), 4, a1)
    obs2, _ = _rollout(GrindingEnv(episode_seconds=SHORT, operator=True), 4, -a1)
    np.testing.assert_array_equal(obs1, obs2)
    obs3, _ = _rollout(GrindingEnv(episode_seconds=SHORT), 4, a1)
    assert not np.array_equal(obs1, obs3)


def test_tool_velocity_action_moves_the_drum():
    env = GrindingEnv(episode_seconds=1.0, max_tool_speed=0.02)
    _, info = env.reset(seed=5)
    x0 = info["tool_position"][0]
    for _ in range(60):
        _, _, _, _, info = env.step(np.array([-1.0, 0.0], np.float32))
    assert info["tool_position"][0] < x0 - 2e-3  # -x command moved the drum towards -x


def test_valve_action_mode():
    env = GrindingEnv(episode_seconds=SHORT, action_mode="valve")
    assert env.action_space.shape == (3,)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.5, -0.5, 0.2], np.float32))
    assert np.all(np.isfinite(obs))
    with pytest.raises(ValueError, match="action_mode"):
        GrindingEnv(action_mode="torque")


def test_workspace_exit_terminates_with_a_penalty():
    env = GrindingEnv(episode_seconds=SHORT, workspace_low=(5.0, -1.0, -1.0), workspace_high=(6.0, 1.0, 1.0))
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert terminated and not truncated
    assert info["reward_workspace"] == -1.0 and reward <= -1.0


def test_gymnasium_and_sb3_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(gym.make("fdn_env/Grinding-v0", episode_seconds=SHORT).unwrapped, skip_render_check=True)
    sb3_check_env(GrindingEnv(episode_seconds=SHORT), warn=True)


def test_gym_make_overrides_the_yaml_config():
    env = gym.make("fdn_env/Grinding-v0", force_limit=123.0, session="stiff", episode_seconds=SHORT)
    assert env.unwrapped.reward_fn.force_limit == 123.0
    assert env.unwrapped.reward_fn.removal_weight == 10.0  # from configs/env/grinding.yaml
    _, info = env.reset(seed=0)
    assert info["session"] == "stiff"
    env.close()


def test_session_option_and_random_session():
    env = GrindingEnv(session="random", episode_seconds=SHORT)
    sessions = {env.reset(seed=s)[1]["session"] for s in range(12)}
    assert sessions == {"soft", "stiff"}
    _, info = env.reset(seed=0, options={"session": "soft"})
    assert info["session"] == "soft"
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"sesion": "soft"})


# ---------------------------------------------------------------------------------------------------------------
# divergence, with a stand-in simulator that blows up on a chosen tick


@dataclass
class _FakeStep:
    t: float = 0.0
    q: np.ndarray = field(default_factory=lambda: np.full(6, 0.1))
    dp: np.ndarray = field(default_factory=lambda: np.full(6, 1e5))
    ft_raw: np.ndarray = field(default_factory=lambda: np.zeros(6))
    sensor_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    sensor_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wrench_true_base: np.ndarray = field(default_factory=lambda: np.zeros(6))
    contact: bool = False
    removed_volume: float = 0.0
    depth: float = 0.0
    tool_position: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.2]))
    qvel: np.ndarray = field(default_factory=lambda: np.zeros(6))
    diverged: bool = False


class _ExplodingSimulator:
    dt = 0.01
    explode_at = 3

    def __init__(self, config=None):
        self.k = 0

    def reset(self, seed, session, params=None):
        self.k = 0
        return _FakeStep()

    def tool_velocity_to_valve(self, v_xz, pitch_rate=0.0):
        return np.array([v_xz[0], v_xz[1], 0.0])

    def step(self, valve):
        self.k += 1
        s = _FakeStep(t=0.01 * self.k, q=np.full(6, 0.1 + 0.01 * self.k))
        if self.k >= self.explode_at:
            s = replace(s, q=np.full(6, np.nan), diverged=True)
        return s


def test_reset_starts_in_contact_so_random_exploration_meets_the_block():
    """RL-ready start: the default reset feeds the drum into the slot wall; without it the picks start clear."""
    env = GrindingEnv(session="random", episode_seconds=1.0)
    cold = GrindingEnv(session="random", episode_seconds=1.0, engage_seconds=0.0)
    for seed in range(6):
        _, info = env.reset(seed=seed)
        assert info["contact"], seed
        assert info["t"] <= 2.0  # at most engage_seconds of feeding before the episode starts
        env.action_space.seed(seed)
        contacts = []
        for _ in range(20):
            _, _, _, _, info = env.step(env.action_space.sample())
            contacts.append(info["contact"])
        assert any(contacts)
        _, info = cold.reset(seed=seed)
        assert not info["contact"] and info["t"] == 0.0
    with pytest.raises(ValueError, match="engage_speed"):
        GrindingEnv(engage_speed=0.5)


def test_divergence_truncates_with_a_finite_observation(monkeypatch):
    monkeypatch.setattr(grinding_env, "GrindingSimulator", _ExplodingSimulator)
    env = GrindingEnv(episode_seconds=10.0)
    env.reset(seed=0)
    obs_prev = None
    for _ in range(2):
        obs_prev, _, _, truncated, info = env.step(np.zeros(2))
        assert not truncated and not info["diverged"]
    obs, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert truncated and not terminated and info["diverged"] is True
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs, obs_prev)
    # diverging is penalised, never a way out of the other penalties
    assert reward == -env.reward_fn.divergence_penalty < 0 and info["reward_divergence"] == reward
    assert reward == pytest.approx(sum(info[k] for k in REWARD_TERMS))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


# ---------------------------------------------------------------------------------------------------------------
# rendering (skipped where no offscreen GL is available)




@pytest.mark.skipif(not egl_available(), reason="no offscreen OpenGL (MUJOCO_GL=egl) on this machine")
def test_render_rgb_array_and_video(tmp_path):
    env = GrindingEnv(episode_seconds=SHORT, render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()
    assert GrindingEnv(episode_seconds=SHORT).render() is None

    from fdn_env.video import record_episode_video

    path = record_episode_video(tmp_path / "clip.gif", seconds=0.5, fps=10, width=64, height=48)
    import imageio.v3 as iio

    frames = iio.imread(path, index=None)
    assert frames.shape[0] >= 5 and frames.shape[1:3] == (48, 64)


def test_observation_slices_cover_the_vector():
    total = sum(sl.stop - sl.start for sl in OBSERVATION_SLICES.values())
    assert total == 22


def test_operator_mode_reproduces_simulate_episode():
    """Data generation through the env: the operator-driven env steps equal ``simulate_episode`` bit for bit."""
    from fdn_env.dataset import simulate_episode
    from fdn_env.envs.replay_env import ReplayEnv

    env = GrindingEnv(session="stiff", episode_seconds=1.0, operator=True, target_depth=None)  # the plan's d_z
    obs0, info0 = env.reset(seed=11)
    assert obs0[21] == np.float32(env.sim.session_params.plan.d_z - info0["depth"])
    observations = [obs0]
    truncated = False
    while not truncated:
        obs, _, _, truncated, _ = env.step(np.zeros(2))
        observations.append(obs)
    episode = simulate_episode(env.sim.seed, "stiff", seconds=1.0)
    replay = ReplayEnv(source=[episode], target_depth=None)
    replayed = [replay.reset(seed=0)[0]]
    truncated = False
    while not truncated:
        obs, _, _, truncated, _ = replay.step(np.zeros(2))
        replayed.append(obs)
    n = len(replayed)
    assert n == episode.n_samples and len(observations) >= n
    np.testing.assert_array_equal(np.array(observations[:n]), np.array(replayed))
