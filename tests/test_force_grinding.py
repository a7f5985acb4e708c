"""Tests for fdn_env/ForceGrinding-v0 (fdn_env/envs/force_grinding_env.py) and its scripted baselines."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import DummyVecEnv

import fdn_env  # noqa: F401  (registers the envs)
from fdn_env.envs.force_grinding_env import FORCE_OBSERVATION_KEYS, ForceGrindingEnv, normal_force
from fdn_env.envs.force_reward import FORCE_REWARD_TERMS, ForceGrindingReward
from fdn_env.envs.spaces import INFO_KEYS
from policies.force_eval import evaluate_episodes, summarise, write_table
from policies.scripted_force import PositionOnlyForcePolicy, TrueForcePController, TrueNormalForceObservation

ENV_ID = "fdn_env/ForceGrinding-v0"
SHORT = dict(episode_seconds=0.3, static_seconds=0.1)


def _run(env, seed, action, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, info)]
    while True:
        obs, reward, terminated, truncated, info = env.step(np.array([action], dtype=np.float32))
        out.append((obs, info))
        if terminated or truncated:
            return out


def test_normal_force_sign_and_shapes():
    w = np.array([10.0, 0.0, -120.0, 0.0, 1.0, 0.0])  # sensor convention: the reaction of an upward push
    assert normal_force(w) == pytest.approx(120.0)
    batch = np.stack([w, -w])
    np.testing.assert_allclose(normal_force(batch), [120.0, -120.0])
    with pytest.raises(ValueError, match="shape"):
        normal_force(np.zeros(3))


def test_spaces_keys_and_info_contract():
    env = gym.make(ENV_ID, **SHORT)
    assert isinstance(env.observation_space, gym.spaces.Dict)
    assert set(env.observation_space.spaces) == set(FORCE_OBSERVATION_KEYS)
    for key, space in env.observation_space.spaces.items():
        assert space.dtype == np.float32 and np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high)), key
    assert env.observation_space["force_setpoint"].shape == (1,) and env.observation_space["q"].shape == (6,)
    assert env.action_space.shape == (1,) and float(env.action_space.low[0]) == -1.0
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    lo, hi = env.unwrapped.setpoint_range
    assert lo <= float(obs["force_setpoint"][0]) <= hi
    obs2, reward, _, _, info2 = env.step(np.array([0.3], dtype=np.float32))
    for key in (*INFO_KEYS, "ft_base", "normal_force", "force_setpoint", "force_error", "force_limit", "over_limit",
                *FORCE_REWARD_TERMS):
        assert key in info2, key
    assert info2["normal_force"] == pytest.approx(normal_force(info2["wrench"]))
    assert info2["force_error"] == pytest.approx(info2["normal_force"] - info2["force_setpoint"])
    assert reward == pytest.approx(sum(info2[k] for k in FORCE_REWARD_TERMS))
    assert not any(np.shares_memory(obs[k], obs2[k]) for k in obs)
    assert info2["ft_base"].shape == (6,)


def test_checkers_pass():
    env = ForceGrindingEnv(**SHORT)
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(ForceGrindingEnv(**SHORT), warn=True)


def test_deterministic_for_a_seed_and_pickles():
    a = _run(gym.make(ENV_ID, **SHORT), 3, 0.5)
    b = _run(pickle.loads(pickle.dumps(gym.make(ENV_ID, **SHORT))), 3, 0.5)
    assert len(a) == len(b)
    for (oa, ia), (ob, ib) in zip(a, b, strict=True):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        np.testing.assert_array_equal(ia["wrench"], ib["wrench"])
    c = _run(gym.make(ENV_ID, **SHORT), 4, 0.5)
    assert c[0][1]["force_setpoint"] != a[0][1]["force_setpoint"]


def test_reset_options_pin_the_episode_draws():
    env = gym.make(ENV_ID, **SHORT)
    _, info = env.reset(seed=1, options={"force_setpoint": 123.0, "strength_scale": 1.5, "feed": 1.2e-3})
    assert info["force_setpoint"] == 123.0 and info["strength_scale"] == 1.5 and info["feed"] == 1.2e-3
    with pytest.raises(ValueError, match="force_setpoint"):
        env.reset(seed=1, options={"force_setpoint": 1e5})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=1, options={"setpoint": 1.0})


def test_static_phase_then_feed_and_contact_within_a_second():
    env = gym.make(ENV_ID, episode_seconds=1.5, static_seconds=0.2)
    flange = []  # F/T origin x: the arm's own feed (the drum also deflects on its elastomer mount under the cut)
    _, info = env.reset(seed=2)
    steps = [(None, info)]
    flange.append(env.unwrapped._last_step.sensor_position[0])
    while True:
        _, _, terminated, truncated, info = env.step(np.array([0.3], dtype=np.float32))
        steps.append((None, info))
        flange.append(env.unwrapped._last_step.sensor_position[0])
        if terminated or truncated:
            break
    static = [i for _, i in steps[1:] if i["static"]]
    assert len(static) == 20
    assert all(i["reward_force_error"] == 0.0 for i in static)
    x0 = steps[0][1]["tool_position"][0]
    assert abs(static[-1]["tool_position"][0] - x0) < 2e-4  # held still
    moving = [i for _, i in steps[1:] if not i["static"]]
    assert flange[-1] < flange[0] - 5e-4  # fed along -x
    first_contact = next(i["t"] for i in moving if i["contact"])
    assert first_contact - 0.2 <= 1.0
    assert all(0.0 <= i["traverse_progress"] <= 1.0 for i in moving)  # the drum, pushed back on its mount, lags


def test_action_drives_the_normal_force_and_removal():
    env = gym.make(ENV_ID, episode_seconds=3.0, static_seconds=0.0)
    opts = {"strength_scale": 1.2, "force_setpoint": 100.0}
    soft = _run(env, 5, 0.1, opts)
    hard = _run(env, 5, 0.6, opts)
    f_soft = np.mean([i["normal_force"] for _, i in soft[-100:]])
    f_hard = np.mean([i["normal_force"] for _, i in hard[-100:]])
    assert f_hard > 2.0 * f_soft
    assert hard[-1][1]["removed_volume"] > soft[-1][1]["removed_volume"]
    assert hard[-1][1]["depth"] > soft[-1][1]["depth"]


def test_reward_terms():
    r = ForceGrindingReward(force_error_scale=50.0, force_error_clip=4.0, force_limit=300.0)
    t = r.terms(150.0, 100.0, True, 1e-6, False)
    assert t["reward_force_error"] == pytest.approx(-1.0) and t["reward_removal"] == pytest.approx(1.0)
    assert t["reward_force_limit"] == 0.0 and t["reward_workspace"] == 0.0
    over = r.terms(450.0, 100.0, True, 0.0, True)
    assert over["reward_force_error"] == pytest.approx(-4.0)  # clipped
    assert over["reward_force_limit"] == pytest.approx(-2.5) and over["reward_workspace"] == -10.0
    assert r.terms(5000.0, 100.0, True, 0.0, False)["reward_force_limit"] == pytest.approx(-5.0)  # capped spike
    assert r.terms(0.0, 100.0, False, 0.0, False)["reward_force_error"] == pytest.approx(-2.0)
    relative = ForceGrindingReward()  # default: error relative to the set-point
    assert relative.terms(150.0, 100.0, True, 0.0, False)["reward_force_error"] == pytest.approx(-0.5)
    assert relative.terms(300.0, 200.0, True, 0.0, False)["reward_force_error"] == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="force_limit"):
        ForceGrindingReward(force_limit=0.0)


def _late_mean_force(env, policy, seed, options, last_s=2.0):
    obs, info = env.reset(seed=seed, options=options)
    forces = []
    while True:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        forces.append(info["normal_force"])
        if terminated or truncated:
            return float(np.mean(forces[-int(last_s / 0.01):]))


def test_force_feedback_beats_position_only(tmp_path):
    """Force information matters: with the material strength off nominal, the position-only policy settles far from
    the set-point, the true-force P controller much closer (same seed, same calibrated gain), and scores better."""
    make = lambda: TrueNormalForceObservation(gym.make(ENV_ID, episode_seconds=8.0))  # noqa: E731
    gain, setpoint = 290.0, 120.0
    options = {"strength_scale": 1.9, "force_setpoint": setpoint}
    pos_err = abs(_late_mean_force(make(), PositionOnlyForcePolicy(gain), 0, options) - setpoint)
    ctl_err = abs(_late_mean_force(make(), TrueForcePController(gain, kp=2.0), 0, options) - setpoint)
    assert ctl_err < 0.6 * pos_err
    venv = DummyVecEnv([make])
    pos = evaluate_episodes(venv, PositionOnlyForcePolicy(gain), [0], options=options)
    ctl = evaluate_episodes(venv, TrueForcePController(gain, kp=2.0), [0], options=options)
    assert ctl[0]["return"] > pos[0]["return"]
    assert ctl[0]["rms_force_error_N"] < pos[0]["rms_force_error_N"]
    assert pos[0]["steps"] == 850 and pos[0]["force_setpoint_N"] == setpoint
    paths = write_table(pos + ctl, tmp_path, "eval")
    assert paths["csv"].read_text().count("\n") == 3 and "rms_force_error_N" in paths["markdown"].read_text()
    assert summarise(pos + ctl)["episodes"] == 2


def test_render_rgb_array():
    from conftest import egl_available

    if not egl_available():
        pytest.skip("no offscreen OpenGL (EGL) here")
    env = ForceGrindingEnv(render_mode="rgb_array", width=64, height=48, **SHORT)
    env.reset(seed=0)
    frame = env.render()
    env.close()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    assert ForceGrindingEnv(**SHORT).render() is None


def test_divergence_is_penalised_not_a_way_out():
    reward = ForceGrindingReward()
    terms = reward.diverged_terms()
    assert set(terms) == set(FORCE_REWARD_TERMS)
    assert terms["reward_divergence"] == -reward.divergence_penalty < 0
    assert sum(terms.values()) < sum(reward.terms(5000.0, 100.0, True, 0.0, True).values())  # worse than any step
    assert reward.terms(100.0, 100.0, True, 0.0, False)["reward_divergence"] == 0.0
