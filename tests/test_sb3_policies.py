"""Tests for policies/sb3.py and the train-policy / eval-policy commands (smoke-scale training only)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from configs import config_path
from fdn_env.cli import main
from policies.sb3 import (
    OBS_MODES,
    _eval_expression,
    _split_hyperparams,
    evaluate_run,
    load_hyperparams,
    load_run,
    make_vec_env,
    train_policy,
)

ENV_ID = "fdn_env/ForceGrinding-v0"
SHORT_ENV = {"episode_seconds": 0.6, "static_seconds": 0.1}


def _tiny_conf(tmp_path: Path, algo: str = "ppo") -> Path:
    """The shipped hyperparameters with a tiny rollout (fast smoke runs)."""
    hp = load_hyperparams(algo, ENV_ID)
    if algo == "ppo":
        hp.update(n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    else:
        hp.update(learning_starts=50, buffer_size=1000, batch_size=32)
    path = tmp_path / f"{algo}.yaml"
    path.write_text(yaml.safe_dump({ENV_ID: hp}), encoding="utf-8")
    return path


def test_shipped_hyperparams_parse_like_rl_zoo():
    for algo in ("ppo", "sac"):
        special, kwargs = _split_hyperparams(load_hyperparams(algo, ENV_ID), algo)
        assert special["policy"] == "MultiInputPolicy" and special["n_envs"] >= 1 and special["n_timesteps"] > 0
        assert special["normalize"]["norm_obs"] is True  # Δp is ~1e6 Pa
        assert isinstance(kwargs["policy_kwargs"], dict) and "n_envs" not in kwargs
    with pytest.raises(KeyError, match="no hyperparameters"):
        load_hyperparams("ppo", "NoSuchEnv-v0")


def test_hyperparameter_expressions_are_restricted():
    import torch.nn as nn

    assert _eval_expression("dict(net_arch=[64, 64], activation_fn=nn.Tanh)", "t") == {
        "net_arch": [64, 64], "activation_fn": nn.Tanh}
    for bad in ("__import__('os')", "open('x')", "dict(a=os.system)", "[].__class__"):
        with pytest.raises(ValueError):
            _eval_expression(bad, "t")
    special, kwargs = _split_hyperparams({"learning_rate": "lin_1e-3", "normalize": True}, "t")
    assert kwargs["learning_rate"](0.5) == pytest.approx(5e-4) and special["normalize"] == {}


def test_train_then_eval_policy_proprio(tmp_path):
    out = tmp_path / "run"
    config = train_policy("ppo", "proprio", 256, 3, out, env_kwargs=SHORT_ENV, hyperparams_file=_tiny_conf(tmp_path),
                          vec_env="subproc", eval_freq=128, n_eval_episodes=1, progress_bar=False)
    assert config.finished and config.steps_per_s > 0 and config.n_envs == 2
    for name in ("model.zip", "vecnormalize.pkl", "run.json", "learning_curve.png", "best/best_model.zip",
                 "eval/evaluations.npz", "monitor/0.monitor.csv"):
        assert (out / name).is_file(), name
    run = load_run(out)
    assert run.obs == "proprio" and run.runtime["packages"]["mujoco"] and "package_version" in run.code
    rc = main(["eval-policy", str(out), "--episodes", "2"])
    assert rc == 0
    table = (out / "eval.md").read_text()
    for col in ("return", "rms_force_error_N", "max_abs_force_error_N", "time_over_limit_s", "removed_volume_cm3"):
        assert col in table
    assert (out / "eval.csv").read_text().count("\n") == 3  # header + 2 episodes
    again = evaluate_run(out, episodes=2, write=False)  # seeded: the same table twice
    first = [line.split(",") for line in (out / "eval.csv").read_text().splitlines()[1:]]
    assert [float(r[1]) for r in first] == pytest.approx([r["return"] for r in again])


def test_a_run_is_evaluated_in_the_simulator_setting_it_trained_in(tmp_path):
    """``run.json`` records the whole ``SimConfig`` a run trained in, defaults included. When a default changes
    later (simulated here by recording the other drum pose), evaluating the run rebuilds the recorded setting — the
    same episode as naming it — not today's default; a run recorded before the field existed keeps its overrides."""
    import shutil
    from dataclasses import asdict

    from fdn_env.sim import DRUM_POSITIONS, SimConfig

    out = tmp_path / "run"
    train_policy("ppo", "proprio", 128, 0, out, env_kwargs=SHORT_ENV, hyperparams_file=_tiny_conf(tmp_path),
                 vec_env="dummy", eval_freq=10_000, n_eval_episodes=1, progress_bar=False)
    record = json.loads((out / "run.json").read_text())
    assert record["sim_config_resolved"] == json.loads(json.dumps(asdict(SimConfig())))
    other = next(p for p in DRUM_POSITIONS if p != SimConfig().drum_position)

    def variant(name: str, resolved: dict | None, sim_config: dict | None) -> Path:
        run = tmp_path / name
        shutil.copytree(out, run)
        rec = dict(record, sim_config_resolved=resolved, env_kwargs=dict(SHORT_ENV))
        if sim_config is not None:
            rec["env_kwargs"]["sim_config"] = sim_config
        (run / "run.json").write_text(json.dumps(rec))
        return run

    flipped = variant("flipped", dict(record["sim_config_resolved"], drum_position=other), None)
    named = variant("named", None, {"drum_position": other})  # an old run that named the setting
    today = variant("today", None, None)  # an old run of the default: today's default
    rows = {run.name: evaluate_run(run, episodes=1, write=False)[0] for run in (flipped, named, today)}
    assert rows["flipped"] == rows["named"] != rows["today"]  # the drum pose moves the tool (depth error)
    assert evaluate_run(out, episodes=1, write=False)[0] == rows["today"]


def test_train_policy_cli_sac_dummy(tmp_path, capsys):
    rc = main(["train-policy", "--algo", "sac", "--obs", "proprio", "--steps", "120", "--seed", "1", "--out",
               str(tmp_path / "sac"), "--conf-file", str(_tiny_conf(tmp_path, "sac")), "--env-kwargs",
               json.dumps(SHORT_ENV), "--vec-env", "dummy", "--episodes", "1", "--no-progress"])
    assert rc == 0
    assert "env steps/s" in capsys.readouterr().out
    assert json.loads((tmp_path / "sac" / "run.json").read_text())["algo"] == "sac"
    assert main(["train-policy", "--out", str(tmp_path / "x"), "--env-kwargs", "[1]"]) == 2


def test_eval_policy_reports_a_missing_run(tmp_path, capsys):
    assert main(["eval-policy", str(tmp_path)]) == 2
    assert "run.json" in capsys.readouterr().err


@pytest.mark.parametrize("obs", [m for m in OBS_MODES if m != "proprio"])
def test_wrench_observation_modes(tmp_path, obs):
    """sensor / delayed / fdn observations come from fdn_env.wrappers (contract §1/§2); without it, a clear error."""
    has_wrappers = importlib.util.find_spec("fdn_env.wrappers") is not None
    if not has_wrappers:
        with pytest.raises(RuntimeError, match="VecWrenchObservation"):
            train_policy("ppo", obs, 128, 0, tmp_path / obs, env_kwargs=SHORT_ENV,
                         hyperparams_file=_tiny_conf(tmp_path), vec_env="dummy", progress_bar=False)
        return
    source_kwargs = {}
    if obs in ("fdn", "fused"):
        from estimator.testing import tiny_fdn_checkpoint

        source_kwargs = {"forecaster": str(tiny_fdn_checkpoint(tmp_path / "tiny", steps=5))}
    config = train_policy("ppo", obs, 128, 0, tmp_path / obs, env_kwargs=SHORT_ENV,
                          hyperparams_file=_tiny_conf(tmp_path), vec_env="dummy", eval_freq=10**9,
                          progress_bar=False, source_kwargs=source_kwargs)
    assert config.finished and config.source_kwargs == source_kwargs
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize.load(str(tmp_path / obs / "vecnormalize.pkl"), make_vec_env(
        ENV_ID, obs, 1, 0, SHORT_ENV, "dummy", None, source_kwargs))
    assert {"wrench_mean", "wrench_std", "wrench_valid", "force_setpoint"} <= set(venv.observation_space.spaces)
    venv.close()
    rows = evaluate_run(tmp_path / obs, episodes=1, write=False)
    assert np.isfinite(rows[0]["return"]) and rows[0]["steps"] == 70  # 0.7 s episode


def test_a_sensor_trained_policy_runs_on_another_source(tmp_path):
    """Deploy-time substitution: a policy trained on the privileged sensor runs on the FDN estimate with the
    observation layout it was trained on — the FDN's mean, and a zero wrench_std (the sensor never had one) — and
    the table goes to eval_on_fdn.*, leaving the run's own eval table alone; impossible substitutions are refused."""
    from estimator.testing import tiny_fdn_checkpoint
    from policies.sb3 import eval_table_name, policy_vec_env

    out = tmp_path / "sensor"
    train_policy("ppo", "sensor", 128, 0, out, env_kwargs=SHORT_ENV, hyperparams_file=_tiny_conf(tmp_path),
                 vec_env="dummy", eval_freq=10**9, progress_bar=False)
    kw = {"forecaster": str(tiny_fdn_checkpoint(tmp_path / "tiny", steps=5))}
    own, swapped = policy_vec_env(out), policy_vec_env(out, source="fdn", source_kwargs=kw)
    own.reset(), swapped.reset()
    action = np.zeros((1,) + own.action_space.shape, dtype=np.float32)
    for _ in range(60):  # past the 0.1 s offset window and the FDN's warm-up
        own.step(action), swapped.step(action)
    raw_own, raw_fdn = own.get_original_obs(), swapped.get_original_obs()
    own.close(), swapped.close()
    assert np.all(raw_fdn["wrench_std"] == 0.0) and np.all(raw_own["wrench_std"] == 0.0)
    assert not np.allclose(raw_fdn["wrench_mean"], raw_own["wrench_mean"])  # the estimate, not the sensor
    rows = evaluate_run(out, episodes=1, source="fdn", source_kwargs=kw)
    assert np.isfinite(rows[0]["return"]) and rows[0]["steps"] == 70
    assert (out / "eval_on_fdn.csv").is_file() and not (out / "eval.csv").exists()
    assert eval_table_name(True, "fdn") == "eval_best_on_fdn"
    with pytest.raises(ValueError, match="already"):
        evaluate_run(out, episodes=1, source="sensor", write=False)
    with pytest.raises(ValueError, match="source must be one of"):
        evaluate_run(out, episodes=1, source="proprio", write=False)
    proprio = tmp_path / "proprio"
    train_policy("ppo", "proprio", 128, 0, proprio, env_kwargs=SHORT_ENV, hyperparams_file=_tiny_conf(tmp_path),
                 vec_env="dummy", eval_freq=10**9, progress_bar=False)
    with pytest.raises(ValueError, match="proprio"):
        evaluate_run(proprio, episodes=1, source="fdn", write=False)


def test_an_fdn_run_is_evaluated_with_the_forecaster_weights_it_trained_with(tmp_path):
    """An FDN-observing run records its forecaster's weight digest. When the name it gave later holds other weights
    (a re-shipped estimator), evaluation takes the shipped checkpoint whose weights match (``"previous"``) and, where
    none does, warns that it evaluates on today's weights; unchanged weights keep the run's own kwargs."""
    import shutil
    from dataclasses import replace

    from estimator.testing import tiny_fdn_checkpoint
    from policies.sb3 import forecaster_digest, run_source_kwargs

    ckpt = tiny_fdn_checkpoint(tmp_path / "tiny", steps=5)
    out = tmp_path / "fdn"
    config = train_policy("ppo", "fdn", 64, 0, out, env_kwargs=SHORT_ENV, hyperparams_file=_tiny_conf(tmp_path),
                          vec_env="dummy", eval_freq=10**9, progress_bar=False,
                          source_kwargs={"forecaster": str(ckpt)})
    assert load_run(out).forecaster_sha256 == forecaster_digest(str(ckpt)) is not None
    assert run_source_kwargs(config) == {"forecaster": str(ckpt)}
    other = tiny_fdn_checkpoint(tmp_path / "other", steps=7)
    shutil.rmtree(ckpt)
    shutil.copytree(other, ckpt)  # the name now holds another checkpoint (a re-shipped estimator)
    with pytest.warns(UserWarning, match="other weights"):
        assert run_source_kwargs(config) == {"forecaster": str(ckpt)}
    shipped = replace(config, source_kwargs={}, forecaster_sha256=forecaster_digest("previous"))
    assert run_source_kwargs(shipped) == {"forecaster": "previous"}
    today = replace(shipped, forecaster_sha256=forecaster_digest("default"))
    assert run_source_kwargs(today) == {}
    fused = replace(shipped, obs="fused", source_kwargs={"primary_kwargs": {"forecaster": "default"}})
    assert run_source_kwargs(fused) == {"primary_kwargs": {"forecaster": "previous"}}
    for other_source in (replace(shipped, obs="proprio"), replace(fused, source_kwargs={"primary": "sensor"})):
        assert run_source_kwargs(other_source) == other_source.source_kwargs  # no forecaster to pin


def test_model_observer_observations_follow_the_envs_pressure_signal():
    """On a load-pressure env the "observer" and "fused" observation sources read the load pressure (and the fused
    filter's bias state sits on the primary) without being told; on Δp they keep the Δp model."""
    load_env = {**SHORT_ENV, "sim_config": {"actuation_signal": "load"}}
    for env_kwargs, model, bias in ((load_env, "load", "primary"), (SHORT_ENV, "flow_balance", "observer")):
        venv = make_vec_env(ENV_ID, "observer", 1, 0, env_kwargs, "dummy")
        assert venv.source.source.config.pressure_model == model
        obs = venv.reset()
        assert np.all(np.isfinite(obs["wrench_mean"]))
        venv.close()
        venv = make_vec_env(ENV_ID, "fused", 1, 0, env_kwargs, "dummy", source_kwargs={"primary": "sensor"})
        fused = venv.source.source
        assert fused.observer.config.pressure_model == model and fused.config.bias_state == bias
        venv.close()


@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="rl_zoo3 not installed (extra 'rl')")
def test_rl_zoo3_trains_with_the_shipped_yaml(tmp_path):
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID, "--gym-packages", "fdn_env",
           "--conf-file", str(config_path("policy/ppo.yaml")), "-n", "1024", "--log-folder", str(tmp_path),
           "--eval-freq", "-1", "--seed", "0", "--env-kwargs", "episode_seconds:1.0",
           "--hyperparams", "n_envs:2", "n_steps:256", "batch_size:128", "n_epochs:1"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    saved = list(tmp_path.glob("ppo/*/*.zip"))
    assert saved, result.stdout[-2000:]
    assert list(tmp_path.glob("ppo/*/*/vecnormalize.pkl"))
