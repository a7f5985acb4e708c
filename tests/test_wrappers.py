"""fdn_env.wrappers: the wrench-observation wrappers (single, SB3 VecEnv, Gymnasium vector) and the registered ids."""

from __future__ import annotations

import copy
import pickle
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import DummyVecEnv

import fdn_env  # noqa: F401  (registers the ids)
from estimator.sources import SensorSource, WrenchEstimate
from estimator.testing import tiny_fdn_checkpoint
from fdn_env.envs.spaces import OBSERVATION_SLICES
from fdn_env.registration import ENV_SPECS
from fdn_env.wrappers import (
    WRENCH_BOUND,
    EnvAdapter,
    VectorWrenchObservation,
    VecWrenchObservation,
    WrenchObservation,
)

SHORT = {"episode_seconds": 1.5}  # Grinding-v0 episodes of 150 steps: several resets in a short test


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> str:
    torch.set_num_threads(1)
    return str(tiny_fdn_checkpoint(tmp_path_factory.mktemp("wrappers_fdn"), steps=5))


def _fdn(ckpt: str, **kw) -> dict:
    return {"forecaster": ckpt, "static_s": 0.3, **kw}


def _source_kwargs(name: str, ckpt: str) -> dict:
    return {"fdn": _fdn(ckpt), "sensor": {"noise_std": 1.0, "seed": 0}, "delayed": {}, "none": {}}[name]


def _strict_check(env: gym.Env) -> None:
    """Gymnasium's check_env with every warning an error (except its note that a wrapper is applied)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped")
        check_env(env, skip_render_check=True)


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return a.shape == np.shape(b) and np.array_equal(a, b)
    return a == b


# ------------------------------------------------------------------------------------------------------------
# registered ids with defaults
# ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", sorted(ENV_SPECS))
def test_every_registered_id_is_makeable_with_defaults_and_passes_the_checkers(env_id: str) -> None:
    env = gym.make(env_id)
    _strict_check(env.unwrapped)
    with warnings.catch_warnings():  # the passive checker gym.make applies, over a few steps
        warnings.simplefilter("error")
        env = gym.make(env_id)
        env.reset(seed=1)
        for _ in range(20):
            env.step(env.action_space.sample())
    a, b = gym.make(env_id), gym.make(env_id)  # two-env determinism, info included
    ra, rb = a.reset(seed=7), b.reset(seed=7)
    assert _equal(ra[0], rb[0]) and _equal(ra[1], rb[1])
    for _ in range(30):
        sa, sb = a.step(sa_action(a)), b.step(sa_action(b))
        assert all(_equal(x, y) for x, y in zip(sa, sb, strict=True))
    assert "ft_base" in ra[1] and ra[1]["ft_base"].shape == (6,)
    clone = pickle.loads(pickle.dumps(a.unwrapped))
    assert _equal(clone.step(np.zeros(a.action_space.shape, np.float32))[0],
                  a.unwrapped.step(np.zeros(a.action_space.shape, np.float32))[0])


def sa_action(env: gym.Env) -> np.ndarray:
    """The deterministic action both envs of the determinism test take."""
    return np.full(env.action_space.shape, 0.25, dtype=np.float32)


# ------------------------------------------------------------------------------------------------------------
# wrapped envs
# ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("source", ["fdn", "sensor", "delayed", "none"])
@pytest.mark.parametrize("env_id", sorted(ENV_SPECS))
def test_wrapped_envs_pass_gymnasium_and_sb3_checkers(env_id: str, source: str, ckpt: str) -> None:
    env = gym.make(env_id, wrench_source=source, wrench_source_kwargs=_source_kwargs(source, ckpt),
                   wrench_horizons_s=(0.1, 0.5))
    assert isinstance(env.unwrapped, gym.Env) and env.get_wrapper_attr("source") is not None
    _strict_check(env)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message="Your observation wrench_(mean|std) has an unconventional shape")
        sb3_check_env(env, warn=True, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    space = env.observation_space
    assert isinstance(space, spaces.Dict) and {"wrench_mean", "wrench_std", "wrench_valid"} <= set(space.spaces)
    assert space["wrench_mean"].shape == (2, 6) and np.isfinite(space["wrench_mean"].high).all()
    np.testing.assert_array_equal(space["wrench_std"].high[0], WRENCH_BOUND.astype(np.float32))
    base = gym.make(env_id).observation_space
    own = set(base.spaces) if isinstance(base, spaces.Dict) else set(OBSERVATION_SLICES)
    assert set(space.spaces) == own | {"wrench_mean", "wrench_std", "wrench_valid"}
    kw = _source_kwargs(source, ckpt)
    flat = gym.make(env_id, wrench_source=source, wrench_source_kwargs=kw, wrench_flatten=True)
    _strict_check(flat)
    assert isinstance(flat.observation_space, spaces.Box)
    dict_env = gym.make(env_id, wrench_source=source, wrench_source_kwargs=kw)
    fobs, _ = flat.reset(seed=3)
    dobs, _ = dict_env.reset(seed=3)
    np.testing.assert_array_equal(fobs, spaces.flatten(dict_env.observation_space, dobs))


def test_box_env_is_split_into_its_named_fields_and_warm_up_is_explicit(ckpt: str) -> None:
    raw = gym.make("fdn_env/GrindingReplay-v0")
    env = WrenchObservation(gym.make("fdn_env/GrindingReplay-v0"), "fdn", source_kwargs=_fdn(ckpt, static_s=0.5))
    r_obs, _ = raw.reset(seed=0)
    obs, info = env.reset(seed=0)
    valid = [float(obs["wrench_valid"][0])]
    for name, sl in OBSERVATION_SLICES.items():
        np.testing.assert_array_equal(obs[name], r_obs[sl])
    for _ in range(150):
        r_obs = raw.step(np.zeros(2))[0]
        obs = env.step(np.zeros(2))[0]
        valid.append(float(obs["wrench_valid"][0]))
        assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs["q"], r_obs[OBSERVATION_SLICES["q"]])
    assert valid[:99] == [0.0] * 99 and valid[99:] == [1.0] * 52  # L = 100 samples (> the 0.5 s offset window)


class _Exploding:
    """A one-stream source that works for 5 calls, then raises or returns NaN."""

    privileged = False
    n_streams, horizons_s = 1, (0.1,)

    def __init__(self, mode: str) -> None:
        self.mode, self.calls = mode, 0

    def reset(self, stream_ids=None, **kwargs):
        pass

    def update(self, q, u, measurement=None):
        self.calls += 1
        if self.calls > 5:
            if self.mode == "raise":
                raise FloatingPointError("boom")
            return WrenchEstimate(np.full((1, 1, 6), np.nan), np.ones((1, 1, 6)), np.ones(1, bool), np.ones(1, bool))
        return WrenchEstimate(np.full((1, 1, 6), 10.0), np.ones((1, 1, 6)), np.ones(1, bool), np.ones(1, bool))


@pytest.mark.parametrize("mode", ["raise", "nan"])
def test_a_failing_source_never_reaches_the_policy_as_nan(mode: str) -> None:
    env = WrenchObservation(gym.make("fdn_env/GrindingReplay-v0"), _Exploding(mode), flatten=True)
    obs, _ = env.reset(seed=0)
    with pytest.warns(RuntimeWarning, match="_Exploding failed"):
        for _ in range(10):
            obs = env.step(np.zeros(2))[0]
            assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    d = spaces.unflatten(env._builder.dict_space, obs)
    assert d["wrench_valid"][0] == 0.0 and (d["wrench_mean"] == 10.0).all() and (d["wrench_std"] == 3.0).all()


def test_sensor_source_needs_the_measurement_and_other_envs_use_an_adapter() -> None:
    class Plain(gym.Env):
        observation_space = spaces.Box(-10, 10, (5,), np.float32)
        action_space = spaces.Box(-1, 1, (1,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.k = 0
            return np.zeros(5, np.float32), {}

        def step(self, action):
            self.k += 1
            return np.full(5, 0.01 * self.k, np.float32), 0.0, False, self.k >= 50, {"force": np.full(6, self.k)}

    with pytest.raises(KeyError, match="no observation field 'q'"):
        WrenchObservation(Plain(), "none").reset(seed=0)
    with pytest.raises(ValueError, match="reads the F/T measurement"):
        WrenchObservation(Plain(), "sensor", adapter=EnvAdapter(q=slice(0, 2), u=slice(2, 4))).reset(seed=0)
    adapter = EnvAdapter(q=slice(0, 2), u=lambda obs, info: obs[2:4] * 1e6,
                         measurement=lambda obs, info: info.get("force", np.zeros(6)))
    env = WrenchObservation(Plain(), "sensor", adapter=adapter, source_kwargs={"static_s": 0.0})
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "wrench_mean", "wrench_std", "wrench_valid"}
    obs = env.step(np.zeros(1))[0]
    assert obs["wrench_valid"][0] == 1.0 and (obs["wrench_mean"] == 1.0).all()  # reading 1 − offset 0 (first: zeros)
    _strict_check(env)


def test_wrapper_state_survives_pickle_and_deepcopy(ckpt: str) -> None:
    env = WrenchObservation(gym.make("fdn_env/Grinding-v0", **SHORT), "fdn", source_kwargs=_fdn(ckpt))
    env.reset(seed=4)
    for _ in range(110):
        env.step(sa_action(env))
    clones = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    ref = [env.step(sa_action(env))[0] for _ in range(5)]
    assert ref[-1]["wrench_valid"][0] == 1.0
    for clone in clones:
        got = [clone.step(sa_action(env))[0] for _ in range(5)]
        assert all(_equal(a, b) for a, b in zip(got, ref, strict=True))


# ------------------------------------------------------------------------------------------------------------
# single vs vectorised
# ------------------------------------------------------------------------------------------------------------


def _single_run(env_id: str, seed: int, n_steps: int, source: str, kw: dict, env_kw: dict) -> list:
    """Observations of one WrenchObservation env under the constant action, resetting (unseeded) at episode ends."""
    env = WrenchObservation(gym.make(env_id, **env_kw), source, source_kwargs=kw, horizons_s=(0.1, 0.3))
    obs, _ = env.reset(seed=seed)
    out = [(obs, None)]
    for _ in range(n_steps):
        obs, _, term, trunc, _ = env.step(sa_action(env))
        if term or trunc:
            final = obs
            obs, _ = env.reset()
            out.append((obs, final))
        else:
            out.append((obs, None))
    return out


@pytest.mark.parametrize("source", ["fdn", "sensor"])
def test_sb3_vec_wrapper_equals_single_env_wrappers(source: str, ckpt: str) -> None:
    n_envs, n_steps, seed = 3, 420, 10
    kw = _fdn(ckpt) if source == "fdn" else {"noise_std": 2.0, "static_s": 0.3}
    venv = VecWrenchObservation(DummyVecEnv([lambda: gym.make("fdn_env/Grinding-v0", **SHORT)] * n_envs), source,
                                source_kwargs=kw, horizons_s=(0.1, 0.3))
    venv.seed(seed)
    obs = venv.reset()
    singles = [_single_run("fdn_env/Grinding-v0", seed + i, n_steps, source, kw, SHORT) for i in range(n_envs)]
    action = np.stack([sa_action(venv)] * n_envs)
    n_done = 0
    for t in range(n_steps + 1):
        if t > 0:
            obs, _, dones, infos = venv.step(action)
        for i in range(n_envs):
            want, final = singles[i][t]
            for k in want:
                np.testing.assert_allclose(obs[k][i], want[k], rtol=1e-5, atol=1e-4, err_msg=f"t={t} env {i} {k}")
            if t > 0 and dones[i]:
                n_done += 1
                term = infos[i]["terminal_observation"]
                assert set(term) == set(want)
                for k in final:
                    np.testing.assert_allclose(term[k], final[k], rtol=1e-5, atol=1e-4)
    assert n_done == 2 * n_envs and obs["wrench_valid"].all()


def test_gymnasium_vector_wrapper_equals_single_env_wrappers(ckpt: str) -> None:
    n_envs, n_steps, seed = 2, 320, 20
    kw = _fdn(ckpt)
    venv = VectorWrenchObservation(gym.make_vec("fdn_env/Grinding-v0", n_envs, vectorization_mode="sync",
                                                **SHORT), "fdn", source_kwargs=kw, horizons_s=(0.1, 0.3))
    assert venv.single_observation_space["wrench_mean"].shape == (2, 6)
    obs, _ = venv.reset(seed=seed)
    singles = [_single_run("fdn_env/Grinding-v0", seed + i, n_steps, "fdn", kw, SHORT) for i in range(n_envs)]
    flat = [[o for o, final in s for o in ([final, o] if final is not None else [o])] for s in singles]  # NEXT_STEP
    action = np.full(venv.action_space.shape, 0.25, dtype=np.float32)
    for t in range(n_steps):
        for i in range(n_envs):
            for k, v in flat[i][t].items():
                np.testing.assert_allclose(obs[k][i], v, rtol=1e-5, atol=1e-4, err_msg=f"t={t} env {i} {k}")
        assert venv.observation_space.contains(obs)
        obs = venv.step(action)[0]


def test_gymnasium_same_step_autoreset_rewrites_final_obs() -> None:
    kw = {"static_s": 0.3}
    venv = VectorWrenchObservation(
        gym.make_vec("fdn_env/Grinding-v0", 2, vectorization_mode="sync",
                     vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}, **SHORT),
        "sensor", source_kwargs=kw, horizons_s=(0.1, 0.3))
    single = _single_run("fdn_env/Grinding-v0", 5, 160, "sensor", kw, SHORT)
    obs, _ = venv.reset(seed=5)
    action = np.full(venv.action_space.shape, 0.25, dtype=np.float32)
    n_final = 0
    for t in range(1, 161):
        obs, _, term, trunc, info = venv.step(action)
        want, final = single[t]
        if final is not None:
            n_final += 1
            assert trunc[0] and set(info["final_obs"][0]) == set(final)
            for k in final:
                np.testing.assert_allclose(info["final_obs"][0][k], final[k], rtol=1e-6, atol=1e-6)
        for k in want:
            np.testing.assert_allclose(obs[k][0], want[k], rtol=1e-6, atol=1e-6, err_msg=f"t={t} {k}")
    assert n_final == 1


def test_gym_make_wrench_source_gives_the_wrapped_env(ckpt: str, tmp_path: Path) -> None:
    env = gym.make("fdn_env/Grinding-v0", wrench_source="delayed")
    assert isinstance(env.unwrapped, fdn_env.envs.GrindingEnv)
    assert env.get_wrapper_attr("source").source.delay_samples == 10
    assert env.spec.kwargs["wrench_source"] == "delayed" and not env.spec.additional_wrappers
    assert isinstance(gym.make("fdn_env/Grinding-v0").observation_space, spaces.Box)
    src = SensorSource(n_streams=2)
    with pytest.raises(ValueError, match="n_streams=2"):
        WrenchObservation(gym.make("fdn_env/GrindingReplay-v0"), src)
    vec = gym.make_vec("fdn_env/GrindingReplay-v0", 2, vectorization_mode="sync", wrench_source="none")
    obs, _ = vec.reset(seed=0)  # each sub-env wrapped on its own (VectorWrenchObservation batches the calls)
    assert obs["wrench_mean"].shape == (2, 1, 6) and not obs["wrench_valid"].any()


def test_named_sources_use_the_envs_static_phase_for_their_offset_window():
    """ForceGrinding-v0 holds the drum still for 0.5 s only: a 3 s offset window would average contact forces in."""
    import gymnasium as gym

    from fdn_env.wrappers import WrenchObservation

    env = gym.make("fdn_env/ForceGrinding-v0", wrench_source="sensor")
    wrapper = env
    while not isinstance(wrapper, WrenchObservation):
        wrapper = wrapper.env
    assert wrapper.source.static_s == env.unwrapped.static_seconds == 0.5
    explicit = gym.make("fdn_env/ForceGrinding-v0", wrench_source="sensor", wrench_source_kwargs={"static_s": 0.2})
    while not isinstance(explicit, WrenchObservation):
        explicit = explicit.env
    assert explicit.source.static_s == 0.2


def test_an_estimator_trained_on_differential_pressure_refuses_a_load_pressure_env():
    """The shipped FDN learned Δp; an env whose ``dp`` is the load pressure would feed it another signal."""
    with pytest.raises(ValueError, match="u_kind"):
        gym.make("fdn_env/ForceGrinding-v0", sim_config={"actuation_signal": "load"}, wrench_source="fdn")
    env = gym.make("fdn_env/ForceGrinding-v0", wrench_source="sensor", sim_config={"actuation_signal": "load"})
    env.close()  # a sensor source has no training signal to mismatch
