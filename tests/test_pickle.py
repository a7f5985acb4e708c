"""Pickling and deep-copying the envs (and the simulator): a copy behaves bitwise like the original.

A copy is taken fresh (before ``reset``), right after ``reset`` and mid-episode (after 200 steps); then the original
and the copy are stepped *interleaved* with the same actions, and reset into a next episode, and both must
reproduce, bitwise, a reference env that was never copied (observations, rewards, termination flags and every
``info`` value). Interleaving catches a copy that still writes into the original's memory (raw MuJoCo addresses);
the next episode catches state that ``reset`` writes through a view that a copy turned into a detached array.
"""

from __future__ import annotations

import copy
import pickle
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from conftest import egl_available

import fdn_env  # noqa: F401  (registers the envs)
from fdn_env.generate import default_specs, generate_dataset
from fdn_env.sim import GrindingSimulator

COPIERS: dict[str, Callable[[Any], Any]] = {
    "pickle": lambda obj: pickle.loads(pickle.dumps(obj)),
    "deepcopy": copy.deepcopy,
}
STAGES = {"fresh": None, "after_reset": 0, "mid_episode": 200}
FOLLOW = 100  # steps compared after the copy
AGAIN = 20  # steps compared in the next episode (after another reset)
SEED = 5


def push_down_actions(n: int, seed: int = 0) -> np.ndarray:
    """(n, 2) tool-velocity actions that traverse and push down into the block (so the drum cuts), float32."""
    rng = np.random.default_rng(seed)
    return np.clip(rng.normal([0.3, -0.8], 0.3, (n, 2)), -1.0, 1.0).astype(np.float32)


def assert_bitwise_equal(a: Any, b: Any, where: str) -> None:
    """``a`` and ``b`` are the same value, bit for bit (arrays: dtype, shape, bytes; floats: their bits)."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for key in a:
            assert_bitwise_equal(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), f"{where}: lengths {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_bitwise_equal(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        assert a.tobytes() == b.tobytes(), f"{where}: arrays differ\n{a}\n{b}"
    elif isinstance(a, (float, np.floating)):
        assert np.float64(a).tobytes() == np.float64(b).tobytes(), f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def rollout(env: gym.Env, actions: np.ndarray) -> list[tuple]:
    """``(obs, reward, terminated, truncated, info)`` of each action."""
    return [env.step(a) for a in actions]


def action_space_samples(env: gym.Env, n: int, seed: int = 0) -> np.ndarray:
    """(n, ...) seeded samples of ``env``'s action space."""
    env.action_space.seed(seed)
    return np.stack([env.action_space.sample() for _ in range(n)])


def check_copy_behaves_like_original(
    make_env: Callable[[], gym.Env], stage: str, copier: str, actions: np.ndarray | None = None
) -> list[tuple]:
    """Copy an env at ``stage`` with ``copier``; return the reference rollout after the copy point.

    ``actions``: at least 200 + ``FOLLOW`` actions; default :func:`push_down_actions`.
    """
    before = STAGES[stage] or 0
    actions = push_down_actions(before + FOLLOW) if actions is None else actions[: before + FOLLOW]
    reference = make_env()
    expected_reset = reference.reset(seed=SEED)
    expected = rollout(reference, actions)
    expected_next = reference.reset(seed=SEED + 1), rollout(reference, actions[:AGAIN])

    original = make_env()
    if stage == "fresh":
        clone = COPIERS[copier](original)
        for env in (original, clone):
            assert_bitwise_equal(env.reset(seed=SEED), expected_reset, f"{stage}/{copier}: reset")
    else:
        assert_bitwise_equal(original.reset(seed=SEED), expected_reset, "reset")
        assert_bitwise_equal(rollout(original, actions[:before]), expected[:before], "steps before the copy")
        clone = COPIERS[copier](original)
    for k in range(before, before + FOLLOW):
        for name, env in (("original", original), ("copy", clone)):
            assert_bitwise_equal(env.step(actions[k]), expected[k], f"{stage}/{copier}: {name} step {k}")
    for name, env in (("original", original), ("copy", clone)):  # the next episode too
        got = env.reset(seed=SEED + 1), rollout(env, actions[:AGAIN])
        assert_bitwise_equal(got, expected_next, f"{stage}/{copier}: {name}'s next episode")
    for env in (reference, original, clone):
        env.close()
    return expected[before:]


# ---------------------------------------------------------------------------------------------------------------
# Grinding-v0


@pytest.mark.parametrize("copier", sorted(COPIERS))
@pytest.mark.parametrize("stage", list(STAGES))
def test_grinding_copy_behaves_like_the_original(stage, copier):
    after = check_copy_behaves_like_original(lambda: gym.make("fdn_env/Grinding-v0"), stage, copier)
    # the compared steps exercise the cutting model, not only free motion
    assert any(info["contact"] for *_, info in after), "the drum never touched the block in the compared steps"


def test_simulator_copy_is_independent_of_the_original():
    sim = GrindingSimulator()
    sim.reset(seed=3, session="stiff")
    for _ in range(50):
        sim.step(sim.tool_velocity_to_valve(np.array([0.003, -0.01])))
    clone = COPIERS["pickle"](sim)
    assert clone.data.model is clone.model  # the copy's data belongs to its own model
    assert clone._d_addr != sim._d_addr and clone._m_addr != sim._m_addr
    assert np.shares_memory(clone._qref, clone._vm) and not np.shares_memory(clone._qref, sim._vm)
    assert np.shares_memory(clone._mj_views[0], clone.data.qpos)
    # the original moves on alone: the copy's state stays where it was copied
    qpos = clone.data.qpos.copy()
    for _ in range(20):
        sim.step(sim.tool_velocity_to_valve(np.array([0.003, -0.01])))
    np.testing.assert_array_equal(clone.data.qpos, qpos)
    assert not np.array_equal(sim.data.qpos, qpos)


def array_attributes(obj: Any, path: str = "sim", seen: set[int] | None = None) -> dict[str, np.ndarray]:
    """Every numpy array reachable from ``obj`` through attributes of fdn_env objects, dicts, lists and tuples."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return {}
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return {path: obj}
    if isinstance(obj, dict):
        items = [(f"{path}[{k!r}]", v) for k, v in obj.items()]
    elif isinstance(obj, (list, tuple)):
        items = [(f"{path}[{i}]", v) for i, v in enumerate(obj)]
    elif type(obj).__module__.startswith("fdn_env") and hasattr(obj, "__dict__"):
        items = [(f"{path}.{k}", v) for k, v in vars(obj).items()]
    else:
        return {}
    found: dict[str, np.ndarray] = {}
    for sub_path, value in items:
        found.update(array_attributes(value, sub_path, seen))
    return found


@pytest.mark.parametrize("copier", sorted(COPIERS))
def test_simulator_copy_keeps_every_view_relationship_and_owns_its_arrays(copier):
    """Arrays that share memory in the original (a view into a packed array) share it in the copy, and no array of
    the copy shares memory with the original (so a copy never writes into the original or reads stale state)."""
    sim = GrindingSimulator()
    sim.reset(seed=4, session="soft")
    for _ in range(30):
        sim.step(sim.tool_velocity_to_valve(np.array([0.003, -0.01])))
    clone = COPIERS[copier](sim)
    original_arrays, clone_arrays = array_attributes(sim), array_attributes(clone)
    assert original_arrays.keys() == clone_arrays.keys()
    names = sorted(original_arrays)
    shared = {(a, b) for i, a in enumerate(names) for b in names[i + 1:]
              if np.shares_memory(original_arrays[a], original_arrays[b])}
    assert ("sim._qref", "sim._vm") in shared  # the walk sees the packed valve-mapping views
    for a, b in shared:
        assert np.shares_memory(clone_arrays[a], clone_arrays[b]), f"{a} is no longer a view of {b} in the copy"
    for name in names:
        assert not any(np.shares_memory(clone_arrays[name], x) for x in original_arrays.values()), (
            f"{name} of the copy shares memory with the original"
        )


@pytest.mark.skipif(not egl_available(), reason="no offscreen OpenGL (MUJOCO_GL=egl) on this machine")
@pytest.mark.parametrize("copier", sorted(COPIERS))
def test_rendering_env_pickles_without_its_renderer(copier):
    env = gym.make("fdn_env/Grinding-v0", render_mode="rgb_array", width=48, height=32)
    env.reset(seed=1)
    for a in push_down_actions(30):
        env.step(a)
    frame = env.render()
    clone = COPIERS[copier](env)
    assert clone.unwrapped._renderer is None and env.unwrapped._renderer is not None
    np.testing.assert_array_equal(clone.render(), frame)
    env.close()
    clone.close()


# ---------------------------------------------------------------------------------------------------------------
# every registered id with its defaults


@pytest.mark.parametrize("copier", sorted(COPIERS))
@pytest.mark.parametrize("env_id", sorted(k for k in gym.registry if k.startswith("fdn_env/")))
def test_every_registered_env_copies_mid_episode(env_id, copier):
    probe = gym.make(env_id)
    actions = action_space_samples(probe, STAGES["mid_episode"] + FOLLOW)
    probe.close()
    check_copy_behaves_like_original(lambda: gym.make(env_id), "mid_episode", copier, actions)


# ---------------------------------------------------------------------------------------------------------------
# GrindingReplay-v0 on a short simulated dataset


@pytest.fixture(scope="module")
def replay_dataset(tmp_path_factory):
    directory = tmp_path_factory.mktemp("replay") / "ds"
    generate_dataset(directory, default_specs(episodes=1, seconds=5.0, seed=2), workers=1, progress=False,
                     summary=False)
    return directory


@pytest.mark.parametrize("copier", sorted(COPIERS))
@pytest.mark.parametrize("stage", list(STAGES))
def test_replay_copy_behaves_like_the_original(replay_dataset, stage, copier):
    after = check_copy_behaves_like_original(
        lambda: gym.make("fdn_env/GrindingReplay-v0", source=str(replay_dataset)), stage, copier
    )
    assert after[-1][4]["row"] == (STAGES[stage] or 0) + FOLLOW  # the replay moved on row by row


@pytest.mark.skipif(not egl_available(), reason="no offscreen OpenGL (MUJOCO_GL=egl) on this machine")
def test_rendering_replay_pickles_without_its_renderer(replay_dataset):
    env = gym.make("fdn_env/GrindingReplay-v0", source=str(replay_dataset), render_mode="rgb_array", width=48,
                   height=32)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(2, np.float32))
    frame = env.render()
    clone = COPIERS["pickle"](env)
    assert clone.unwrapped._renderer is None
    np.testing.assert_array_equal(clone.render(), frame)
    env.close()
    clone.close()
