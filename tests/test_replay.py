"""Tests for fdn_env/GrindingReplay-v0 (fdn_env/envs/replay_env.py) and the shared spaces/reward modules."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import egl_available

import fdn_env  # noqa: F401  (registers the envs)
from estimator.episodes import save_dataset, save_episode
from estimator.signal import causal_savgol_derivatives, remove_static_offset, wrench_sensor_to_base
from estimator.testing import synthetic_episode
from fdn_env.authors_layout import write_authors_episode
from fdn_env.envs.replay_env import ReplayEnv
from fdn_env.envs.reward import REWARD_TERMS, GrindingReward
from fdn_env.envs.spaces import INFO_KEYS, OBSERVATION_SLICES, ObservationBuilder, validate_action


def _sim_like(n: int, seed: int, session: str = "soft"):
    """A synthetic episode with the simulator's ground-truth extras."""
    ep = synthetic_episode(n, seed=seed, session=session)
    t = ep.t
    tool = np.stack([1.2 - 1e-3 * t, np.zeros_like(t), 0.2 - 1e-4 * t], axis=1)
    ep.extras.update(
        {
            "tool_position": tool,
            "depth": np.clip(1e-3 * t, 0, 0.013),
            "removed_volume": 1e-6 * t,
            "qvel_true": np.gradient(ep.q, t, axis=0),
        }
    )
    return ep


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay_ds")
    save_dataset([_sim_like(400, 0), _sim_like(300, 1, "stiff")], d)
    return d


def test_reset_and_steps_follow_the_record_and_truncate_at_its_end(dataset_dir):
    env = ReplayEnv(source=dataset_dir, episode_order="sequential")
    ep = env.episodes[0]
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(INFO_KEYS) <= set(info)
    assert info["episode"] == ep.name and info["row"] == 0
    np.testing.assert_allclose(obs[OBSERVATION_SLICES["q"]], ep.q[0].astype(np.float32))
    np.testing.assert_allclose(obs[OBSERVATION_SLICES["qvel"]], ep.extras["qvel_true"][0].astype(np.float32))
    np.testing.assert_allclose(obs[OBSERVATION_SLICES["dp"]], ep.u[0].astype(np.float32))
    steps, truncated, last = 0, False, None
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated
        assert np.isfinite(reward)
        steps += 1
        assert info["row"] == steps
        np.testing.assert_allclose(info["wrench"], ep.extras["wrench_true_base"][steps])
        tool = ep.extras["tool_position"][steps]
        np.testing.assert_allclose(obs[OBSERVATION_SLICES["tool_position"]], tool, rtol=1e-6)
        expected_error = 0.013 - ep.extras["depth"][steps]
        np.testing.assert_allclose(obs[OBSERVATION_SLICES["depth_error"]], [expected_error], rtol=1e-5, atol=1e-8)
        assert reward == pytest.approx(sum(info[k] for k in REWARD_TERMS))
        last = info
    assert steps == ep.n_samples - 1
    assert last["t"] == pytest.approx(ep.t[-1])
    with pytest.raises(RuntimeError, match="has ended"):
        env.step(np.zeros(2))
    # sequential order: the next reset opens the second episode
    _, info = env.reset()
    assert info["episode"] == env.episodes[1].name


def test_observations_and_infos_are_fresh_arrays(dataset_dir):
    env = ReplayEnv(source=dataset_dir)
    obs0, info0 = env.reset(seed=1, options={"episode": 0})
    obs1, _, _, _, info1 = env.step(np.zeros(2))
    assert not np.shares_memory(obs0, obs1)
    obs1[:] = 0.0
    info1["wrench"][:] = 0.0
    obs_again, info_again = env.reset(options={"episode": 0})
    np.testing.assert_array_equal(obs_again, obs0)
    _, _, _, _, info_step = env.step(np.zeros(2))
    assert np.any(info_step["wrench"] != 0.0)


def test_action_validation():
    space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    np.testing.assert_array_equal(validate_action([3.0, -7.0], space), [1.0, -1.0])
    with pytest.raises(ValueError, match=r"action=\[nan, 0.0\]"):
        validate_action([np.nan, 0.0], space)
    with pytest.raises(ValueError, match="action"):
        validate_action([np.inf, 0.0], space)
    with pytest.raises(ValueError, match="shape"):
        validate_action([0.0, 0.0, 0.0], space)


def test_nan_action_raises_in_the_env(dataset_dir):
    env = ReplayEnv(source=dataset_dir)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0], np.float32))


def test_random_order_is_seeded(dataset_dir):
    env = ReplayEnv(source=dataset_dir, episode_order="random")
    names_a = [env.reset(seed=s)[1]["episode"] for s in range(8)]
    names_b = [env.reset(seed=s)[1]["episode"] for s in range(8)]
    assert names_a == names_b
    assert len(set(names_a)) == 2


def test_reset_options(dataset_dir):
    env = ReplayEnv(source=dataset_dir)
    ep = env.episodes[1]
    obs, info = env.reset(options={"episode": ep.name, "start": 100, "target_depth": 0.02})
    assert info["row"] == 100 and info["episode"] == ep.name
    np.testing.assert_allclose(obs[21], 0.02 - ep.extras["depth"][100], rtol=1e-5)
    with pytest.raises(ValueError, match="no such episode"):
        env.reset(options={"episode": "missing"})
    with pytest.raises(ValueError, match="start"):
        env.reset(options={"episode": 0, "start": 10_000})


def test_reward_terms_follow_the_record(dataset_dir):
    env = ReplayEnv(source=dataset_dir, removal_weight=2.0, force_limit=50.0)
    ep = env.episodes[0]
    env.reset(options={"episode": 0, "start": 200})
    _, _, _, _, info = env.step(np.zeros(2))
    k = 201
    removed = ep.extras["removed_volume"]
    assert info["reward_removal"] == pytest.approx(2.0 * (removed[k] - removed[k - 1]) * 1e6)
    force = np.linalg.norm(ep.extras["wrench_true_base"][k, :3])
    assert info["reward_force"] == pytest.approx(-max(force - 50.0, 0.0) / 50.0)
    assert info["contact"] == bool(ep.extras["contact"][k])
    if info["contact"]:
        assert info["reward_depth"] == pytest.approx(-0.01 * abs(0.013 - ep.extras["depth"][k]) * 1e3)
    assert info["reward_workspace"] == 0.0


def test_reward_parameters_are_validated():
    with pytest.raises(ValueError, match="removal_weight"):
        GrindingReward(removal_weight=-1.0)
    with pytest.raises(ValueError, match="force_limit"):
        GrindingReward(force_limit=0.0)
    terms = GrindingReward().terms(1e-6, 0.002, True, 500.0, True)
    assert terms == pytest.approx(
        {"reward_removal": 10.0, "reward_depth": -0.02, "reward_force": -0.25, "reward_workspace": -1.0,
         "reward_divergence": 0.0}
    )


def test_missing_fields_get_documented_defaults(tmp_path):
    ep = synthetic_episode(300, seed=3)
    del ep.extras["wrench_true_base"]
    path = save_episode(ep, tmp_path / "bare")
    env = ReplayEnv(source=path)
    obs, info = env.reset(seed=0)
    qvel, _ = causal_savgol_derivatives(ep.q, 100.0)
    expected_wrench = remove_static_offset(
        wrench_sensor_to_base(ep.wrench_raw, ep.sensor_rotation), ep.t, ep.metadata["static_window_s"]
    )
    for k in range(1, 5):
        obs, _, _, _, info = env.step(np.zeros(2))
        np.testing.assert_allclose(obs[OBSERVATION_SLICES["qvel"]], qvel[k].astype(np.float32), rtol=1e-6)
        np.testing.assert_allclose(info["wrench"], expected_wrench[k])
        assert info["removed_volume"] == 0.0 and info["depth"] == 0.0
        np.testing.assert_array_equal(info["tool_position"], np.zeros(3))
        assert obs[21] == 0.0 and info["reward_workspace"] == 0.0
    assert np.all(np.isfinite(obs))


def test_replays_the_authors_layout(tmp_path):
    rng = np.random.default_rng(0)
    n = 250
    arrays = {
        "dq": np.cumsum(rng.normal(0, 1e-3, (n, 6)), axis=0),
        "q0": np.tile(rng.uniform(-1, 1, 6), (n, 1)),
        "ft": rng.normal(0, 50, (n, 6)),
        "qvel": rng.normal(0, 0.1, (n, 6)),
        "dp": rng.normal(0, 1e6, (n, 6)),
    }
    write_authors_episode(tmp_path, "Ground_1st_Test_1_20220716", arrays)
    env = ReplayEnv(source=tmp_path)
    obs, info = env.reset(seed=0)
    f32 = {k: v.astype(np.float32).astype(np.float64) for k, v in arrays.items()}
    for k in range(1, 4):
        obs, _, _, _, info = env.step(np.zeros(2))
        np.testing.assert_allclose(obs[OBSERVATION_SLICES["q"]], (f32["dq"][k] + f32["q0"][k]).astype(np.float32))
        np.testing.assert_allclose(obs[OBSERVATION_SLICES["qvel"]], f32["qvel"][k].astype(np.float32))
        np.testing.assert_allclose(obs[OBSERVATION_SLICES["dp"]], f32["dp"][k].astype(np.float32))
        np.testing.assert_allclose(info["wrench"], f32["ft"][k])
        assert info["contact"] is False
    assert set(INFO_KEYS) <= set(info)


def test_episode_objects_as_source_and_joint_count_check():
    env = ReplayEnv(source=[_sim_like(120, 5)], action_mode="valve")
    assert env.action_space.shape == (3,)
    env.reset(seed=0)
    env.step(np.zeros(3))
    env7 = ReplayEnv(source=synthetic_episode(100, n_joints=7))
    with pytest.raises(ValueError, match="6 joints"):
        env7.reset(seed=0)


def test_default_source_is_the_shipped_sample_episode():
    from fdn_env.sample_data import SAMPLE_EPISODE

    env = ReplayEnv()
    obs, info = env.reset(seed=0)
    assert info["episode"] == "sample_episode" and SAMPLE_EPISODE.stat().st_size <= 1_100_000
    assert env.observation_space.contains(obs) and info["ft_base"].shape == (6,)
    n, contact, truncated = 0, 0, False
    while not truncated:
        obs, _, _, truncated, info = env.step(env.action_space.sample())
        n += 1
        contact += info["contact"]
    assert n >= 1999 and contact > n // 2  # >= 20 s, mostly cutting


def test_constructor_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ReplayEnv(source=tmp_path / "nothing")
    with pytest.raises(ValueError, match="action_mode"):
        ReplayEnv(source=[_sim_like(50, 0)], action_mode="torque")


def test_gymnasium_and_sb3_checkers(dataset_dir):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = ReplayEnv(source=dataset_dir)
    check_env(env, skip_render_check=True)
    sb3_check_env(ReplayEnv(source=dataset_dir), warn=True)


def test_gym_make_overrides_yaml_defaults(dataset_dir):
    env = gym.make("fdn_env/GrindingReplay-v0", source=str(dataset_dir), force_limit=123.0, episode_order="sequential")
    assert env.unwrapped.reward_fn.force_limit == 123.0
    assert env.unwrapped.reward_fn.removal_weight == 10.0  # YAML default
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    env.close()


def test_builder_sanitises_non_finite_and_out_of_range_values():
    b = ObservationBuilder()
    obs = b.build(np.full(6, np.nan), np.full(6, 1e9), np.full(6, -1e12), np.array([np.inf, 0, 0]), 0.5)
    assert b.space.contains(obs)
    assert np.all(obs[:6] == 0.0)
    assert obs[6] == b.high[6] and obs[12] == b.low[12] and obs[18] == 0.0




@pytest.mark.skipif(not egl_available(), reason="no offscreen OpenGL (MUJOCO_GL=egl) on this machine")
def test_kinematic_replay_rendering():
    ep = _sim_like(50, 0)
    ep.q[:, 1] = np.linspace(-0.2, 0.4, ep.n_samples)  # swing J2 so the frames differ
    env = ReplayEnv(source=[ep], render_mode="rgb_array", width=80, height=60)
    assert env.render() is None  # nothing to show before reset
    env.reset(seed=0)
    first = env.render()
    for _ in range(40):
        env.step(np.zeros(2))
    last = env.render()
    assert first.shape == (60, 80, 3) and first.dtype == np.uint8
    assert np.abs(first.astype(int) - last.astype(int)).sum() > 0
    env.close()
    with pytest.raises(ValueError, match="render_mode"):
        ReplayEnv(source=[ep], render_mode="human")
