"""Closed-loop harness (policies/closed_loop.py), the force metrics (policies/force_metrics.py) and graceful
degradation under estimator dropout (NaN / missing samples for 0.5 s, a source that raises)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from policies.closed_loop import (
    ClosedLoopConfig,
    _make_env,
    build_rows,
    format_table,
    run_closed_loop,
    run_episode,
    summarise_rows,
)
from policies.force_metrics import METRIC_DESCRIPTIONS, METRIC_KEYS, episode_force_metrics


def test_episode_force_metrics_values():
    f = np.array([0.0, 100.0, 150.0, 350.0, 100.0])
    sp = np.full(5, 100.0)
    contact = np.array([False, True, True, True, True])
    m = episode_force_metrics(f, sp, contact, 2e-6, np.array([0.0, 1e-3, -1e-3, 0.0, 0.0]), 0.01, 300.0, 5.0)
    assert m["rms_force_error_N"] == pytest.approx(np.sqrt((0 + 50**2 + 250**2 + 0) / 4))
    assert m["max_abs_force_error_N"] == 250.0
    assert m["time_over_limit_s"] == pytest.approx(0.01)
    assert m["removed_volume_cm3"] == pytest.approx(2.0)
    assert m["rms_depth_error_mm"] == pytest.approx(np.sqrt(2 / 5))
    assert m["return"] == 5.0
    assert set(METRIC_KEYS) <= set(m) and set(METRIC_KEYS) <= set(METRIC_DESCRIPTIONS)
    assert np.isnan(episode_force_metrics(f, sp, np.zeros(5, bool), 0.0, np.zeros(5), 0.01, 300.0)[
        "rms_force_error_N"])
    with pytest.raises(ValueError, match="setpoint has 4 samples"):
        episode_force_metrics(f, sp[:4], contact, 0.0, np.zeros(5), 0.01, 300.0)


@pytest.mark.parametrize("mode", ["nan", "missing", "raise"])
def test_estimator_dropout_degrades_gracefully(mode):
    """0.5 s dropout of the learned estimator inside the fused row: no exception, the filter coasts on the
    observer (still valid), its std grows, the controller's infeed limit drops, no force-limit exceedance."""
    cfg = ClosedLoopConfig(rows=("fused",), sessions=("soft",), episodes=1, episode_seconds=3.0,
                           fused_primary="delayed", dropout_at_s=2.0, dropout_s=0.5, dropout_mode=mode,
                           gains={"std_ref": 10.0})
    row = build_rows(cfg)[0]
    env = _make_env(cfg, "soft")
    policy, source = row.make_policy(env), row.make_source(env)
    out = run_episode(env, policy, source, seed=3, options={"force_setpoint": 200.0})
    tr, m = out["traces"], out["metrics"]
    t = tr["t"]
    before = (t > 1.6) & (t < 1.99)
    during = (t > 2.2) & (t < 2.5)
    assert m["time_over_limit_s"] == 0.0 and not tr["over_limit"].any()
    assert np.all(np.isfinite(tr["estimate"][t > 1.0])) and np.all(np.isfinite(tr["estimate_std"]))
    assert tr["valid"][during].all()  # coasting on the model observer
    assert tr["estimate_std"][during].mean() > 1.5 * tr["estimate_std"][before].mean()
    assert tr["speed_limit"][during].mean() < 0.8 * tr["speed_limit"][before].mean()  # the controller slows
    assert np.isfinite(m["rms_force_error_N"]) and np.isfinite(m["nis_per_dof"])
    env.close()


def test_run_closed_loop_writes_tables_and_resumes(tmp_path):
    """Tables, per-episode files, config and figures are written (with the umask's permissions, as any file: result
    directories get shared), and a second run resumes without recomputing."""
    import stat

    cfg = ClosedLoopConfig(rows=("sensor", "open_loop"), sessions=("soft", "stiff"), episodes=1,
                           episode_seconds=1.5)
    old = os.umask(0o022)
    try:
        results = run_closed_loop(cfg, tmp_path, progress=False)
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.rglob("*") if p.is_file()}
    assert modes and all(m == 0o644 for m in modes.values()), modes
    assert len(results) == 4 and {r["row"] for r in results} == {"sensor", "open_loop"}
    files = sorted(p.name for p in (tmp_path / "episodes").glob("*.json"))
    assert files == ["open_loop__soft__0.json", "open_loop__stiff__0.json", "sensor__soft__0.json",
                     "sensor__stiff__0.json"]
    md = (tmp_path / "closed_loop.md").read_text()
    assert "| sensor | all | 2 |" in md and "lower is better" in md
    assert (tmp_path / "closed_loop.csv").is_file() and (tmp_path / "figures" / "force_traces_soft_0.png").is_file()
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["config"]["episodes"] == 1 and "package_version" in config["code"]
    assert config["runtime"]["packages"]["mujoco"] and config["runtime"]["cpu"]  # what the figures depend on
    stamp = (tmp_path / "episodes" / "sensor__soft__0.json").stat().st_mtime_ns
    again = run_closed_loop(cfg, tmp_path, progress=False)  # resumed: nothing recomputed
    assert (tmp_path / "episodes" / "sensor__soft__0.json").stat().st_mtime_ns == stamp
    assert [r["rms_force_error_N"] for r in again] == [r["rms_force_error_N"] for r in results]
    table = format_table(summarise_rows(results))
    assert len(table.splitlines()) == 2 + 6  # header, rule, (2 sessions + all) x 2 rows


@pytest.mark.slow
def test_fdn_and_fused_rows_with_a_tiny_checkpoint(tmp_path):
    from estimator.testing import tiny_fdn_checkpoint

    ckpt = tiny_fdn_checkpoint(tmp_path / "tiny", steps=5)
    cfg = ClosedLoopConfig(rows=("fdn", "fused"), sessions=("soft",), episodes=1, episode_seconds=2.0,
                           checkpoint=str(ckpt), baseline_checkpoint=str(ckpt))
    results = run_closed_loop(cfg, tmp_path / "run", progress=False)
    by_row = {r["row"]: r for r in results}
    assert set(by_row) == {"fdn", "fused", "baseline"}
    assert np.isfinite(by_row["fused"]["nis_per_dof"]) and np.isnan(by_row["fdn"]["nis_per_dof"])
    assert all(np.isfinite(r["rms_force_error_N"]) for r in results)


@pytest.mark.slow
def test_trained_sb3_run_is_a_row(tmp_path):
    from fdn_env.cli import main

    run = tmp_path / "runs" / "ppo_sensor"
    assert main(["train-policy", "--algo", "ppo", "--obs", "sensor", "--steps", "256", "--n-envs", "1",
                 "--vec-env", "dummy", "--episodes", "0", "--eval-freq", "100000", "--out", str(run),
                 "--no-progress"]) == 0
    cfg = ClosedLoopConfig(rows=("sensor",), sessions=("soft",), episodes=1, episode_seconds=1.0,
                           policies_dir=str(tmp_path / "runs"))
    results = run_closed_loop(cfg, tmp_path / "out", progress=False)
    rl = [r for r in results if r["row"] == "rl:ppo_sensor"]
    assert len(rl) == 1 and rl[0]["session"] == "soft"
    assert set(METRIC_KEYS) <= set(rl[0]) and np.isfinite(rl[0]["time_over_limit_s"])  # rms is NaN without contact


def test_a_biased_source_shows_as_estimate_bias_and_a_loop_that_pushes_too_little():
    """A sensor that reads 40 N too high: the loop settles ~40 N below the set-point, and the table says why."""
    from estimator.sources import make_source
    from policies.impedance import ImpedanceController

    class HighBy40:
        def __init__(self):
            self.inner = make_source("sensor", horizons_s=(0.1,), static_s=0.5)
            self.n_streams, self.horizons_s = 1, (0.1,)

        def reset(self, stream_ids=None, **kwargs):
            self.inner.reset(stream_ids, **kwargs)

        def update(self, q, u, measurement=None):
            est = self.inner.update(q, u, measurement)
            mean = est.mean.copy()
            mean[..., 2] -= 40.0  # base-frame fz is minus the normal force here: the estimate reads 40 N high
            return type(est)(mean, est.std, est.valid, est.warm)

    cfg = ClosedLoopConfig(rows=("sensor",), sessions=("soft",), episodes=1, episode_seconds=4.0)
    env = _make_env(cfg, "soft")
    policy = ImpedanceController.from_config(env=env)
    fair = run_episode(env, policy, make_source("sensor", horizons_s=(0.1,), static_s=0.5), seed=5,
                       options={"force_setpoint": 150.0})["metrics"]
    biased = run_episode(env, policy, HighBy40(), seed=5, options={"force_setpoint": 150.0})["metrics"]
    assert abs(fair["estimate_bias_N"]) < 5.0
    assert biased["estimate_bias_N"] == pytest.approx(40.0, abs=8.0)
    assert biased["mean_force_error_N"] < fair["mean_force_error_N"] - 20.0
    env.close()



def test_resume_key_of_the_fused_row_follows_the_resolved_fusion_settings(monkeypatch):
    """A resumed run reuses an episode only when what produced it is unchanged: a changed FusionConfig *default*
    (not visible in the run's own config) re-runs the fused row, and no other row."""
    import dataclasses

    import policies.fusion
    from policies.closed_loop import _config_key, _row_key

    cfg = ClosedLoopConfig(rows=("sensor", "fused"))
    key = _config_key(cfg)

    def row_keys():
        return {row.name: _row_key(key, row) for row in build_rows(cfg)}

    before = row_keys()["fused"]

    @dataclasses.dataclass(frozen=True)
    class ChangedDefaults(policies.fusion.FusionConfig):
        fluctuation_std: tuple[float, ...] | float | None = 12.0

    monkeypatch.setattr(policies.fusion, "FusionConfig", ChangedDefaults)
    assert _config_key(cfg) == key
    assert row_keys()["fused"] != before
    assert row_keys()["sensor"] == key


def test_a_study_directory_gives_one_named_row_per_run(tmp_path):
    """The RL study's layout (<obs>/seed<k>/run.json) gives distinct row names, not three ``rl:seed0``."""
    from policies.closed_loop import _rl_rows

    for obs in ("proprio", "fdn"):
        for seed in (0, 1):
            run = tmp_path / "study" / obs / f"seed{seed}"
            run.mkdir(parents=True)
            (run / "run.json").write_text("{}")
    names = [r.name for r in _rl_rows(ClosedLoopConfig(policies_dir=str(tmp_path / "study")))]
    assert names == ["rl:fdn-seed0", "rl:fdn-seed1", "rl:proprio-seed0", "rl:proprio-seed1"]
    assert [r.name for r in _rl_rows(ClosedLoopConfig(policies_dir=str(tmp_path / "study" / "fdn" / "seed1")))] == [
        "rl:seed1"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no training run"):
        _rl_rows(ClosedLoopConfig(policies_dir=str(tmp_path / "empty")))


def test_rl_rows_summarise_per_mode_over_training_seeds_with_the_gap_closure():
    """Training seeds are the unit: each seed's episode mean is one sample, and the closure is the share of the
    proprio -> sensor return gap a mode's mean return closes; source rows stay out of it."""
    from policies.closed_loop import format_rl_modes, summarise_rl_modes

    def episodes(row, returns, rms):
        return [{"row": row, "session": s, "seed": k, "return": r, "rms_force_error_N": rms}
                for k, (s, r) in enumerate(zip(("soft", "stiff"), returns, strict=True))]

    results = [*episodes("sensor", (0.0, 0.0), 1.0),  # an impedance row: not an RL mode
               *episodes("rl:proprio-seed0", (-600.0, -400.0), 80.0),
               *episodes("rl:proprio-seed1", (-500.0,) * 2, 70.0),
               *episodes("rl:sensor-seed0", (-300.0,) * 2, 50.0), *episodes("rl:sensor-seed1", (-320.0, -280.0), 60.0),
               *episodes("rl:fdn-seed0", (-400.0,) * 2, 65.0), *episodes("rl:fdn-seed1", (-450.0, -350.0), np.nan),
               *episodes("rl:my_run", (-200.0,) * 2, 40.0)]
    summary = summarise_rl_modes(results)
    by_mode = {e["mode"]: e for e in summary["modes"]}
    assert list(by_mode) == ["proprio", "sensor", "fdn", "my_run"]
    assert by_mode["proprio"]["seeds"] == 2 and by_mode["proprio"]["episodes"] == 2
    assert by_mode["proprio"]["return_mean"] == pytest.approx(-500.0)
    assert by_mode["proprio"]["return_std"] == pytest.approx(0.0)  # both seeds average -500
    assert by_mode["proprio"]["rms_force_error_N_std"] == pytest.approx(5.0)  # population std of 80, 70
    assert by_mode["fdn"]["rms_force_error_N_mean"] == pytest.approx(65.0)  # a seed without the metric is skipped
    assert summary["gap"] == pytest.approx(200.0)
    assert summary["closure"] == pytest.approx({"fdn": 50.0, "my_run": 150.0})
    table = format_rl_modes(summary)
    assert "| rl:fdn | 2 | 2 |" in table and table.splitlines()[2].endswith("| – |")  # proprio closes nothing
    assert "| 50 |" in table and "gap proprio → sensor 200.0" in table
    without_reference = summarise_rl_modes([r for r in results if not r["row"].startswith("rl:sensor")])
    assert np.isnan(without_reference["gap"]) and without_reference["closure"] == {}
    assert summarise_rl_modes(results[:2])["modes"] == []


def test_load_pressure_runs_configure_the_env_observer_and_fusion_and_refuse_a_dp_checkpoint(tmp_path):
    """``actuation_signal="load"``: the env reports the load pressure, the observer models it and the fused row's
    bias state sits on the learned primary; an FDN trained on Δp is refused with the reason, before any episode."""
    from estimator.testing import tiny_fdn_checkpoint
    from policies.closed_loop import _config_key, _row_settings

    cfg = ClosedLoopConfig(rows=("observer", "fused"), sessions=("soft",), episodes=1, episode_seconds=2.0,
                           fused_primary="sensor", actuation_signal="load")
    assert _make_env(cfg, "soft").unwrapped.u_kind == "load_pressure_pa"
    fusion = _row_settings("fused", cfg)["fusion"]
    assert fusion["bias_state"] == "primary" and list(fusion["observer_noise_std"]) == [100.0, 45.0, 60.0]
    assert _config_key(cfg) != _config_key(ClosedLoopConfig(rows=cfg.rows, sessions=cfg.sessions, episodes=1,
                                                            episode_seconds=2.0, fused_primary="sensor"))
    results = run_closed_loop(cfg, tmp_path / "run", progress=False)
    assert {r["row"] for r in results} == {"observer", "fused"}
    assert all(np.isfinite(r["estimate_bias_N"]) for r in results)

    ckpt = tiny_fdn_checkpoint(tmp_path / "tiny", steps=2)
    bad = ClosedLoopConfig(rows=("fdn",), sessions=("soft",), episodes=1, episode_seconds=1.0,
                           checkpoint=str(ckpt), actuation_signal="load")
    with pytest.raises(ValueError, match="trained on u_kind 'differential_pressure_pa'"):
        run_closed_loop(bad, tmp_path / "bad", progress=False)
    with pytest.raises(ValueError, match="actuation_signal must be one of"):
        ClosedLoopConfig(actuation_signal="absolute")
    with pytest.raises(ValueError, match="contradicts"):
        ClosedLoopConfig(actuation_signal="load", env_kwargs={"sim_config": {"actuation_signal": "differential"}})


def test_closed_loop_cli_runs_in_the_simulator_sim_config_names(tmp_path, capsys):
    """``fdn closed-loop --sim-config JSON`` runs its episodes in that simulator: the config records it, the same
    seeded episode of another drum pose gives another loop, and a bad field is a usage error naming it."""
    from fdn_env.cli import main

    def run(out, *extra):
        return main(["closed-loop", "--rows", "sensor", "--sessions", "stiff", "--episodes", "1", "--seconds", "1.5",
                     "--figures", "0", "--no-progress", "--out", str(out), *extra])

    for position in ("previous", "current"):
        assert run(tmp_path / position, "--sim-config", json.dumps({"drum_position": position})) == 0
    config = json.loads((tmp_path / "current" / "config.json").read_text())
    assert config["config"]["env_kwargs"] == {"sim_config": {"drum_position": "current"}}
    rms = {p: json.loads(next((tmp_path / p / "episodes").glob("*.json")).read_text())["result"]["rms_force_error_N"]
           for p in ("previous", "current")}
    assert rms["previous"] != rms["current"]
    capsys.readouterr()
    assert run(tmp_path / "bad", "--sim-config", '{"drum_pose": "current"}') == 2
    assert "drum_pose" in capsys.readouterr().err
