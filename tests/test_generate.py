"""Tests for dataset generation (fdn_env/generate.py) and `fdn simulate`, with a fake episode function."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from estimator.episodes import load_dataset
from estimator.testing import synthetic_episode
from fdn_env.generate import EpisodeSpec, default_specs, episode_seed, generate_dataset


def fake_episode(seed: int, session: str, seconds: float | None = None):
    """Stand-in for fdn_env.dataset.simulate_episode: a synthetic episode, length from ``seconds`` (default 4 s)."""
    n = int(round(100 * (seconds if seconds is not None else 4.0)))
    ep = synthetic_episode(n, seed=seed, session=session)
    ep.metadata["worker_pid"] = os.getpid()
    return ep


def failing_episode(seed: int, session: str, seconds: float | None = None):
    if session == "stiff":
        raise FloatingPointError("physics diverged")
    return fake_episode(seed, session, seconds)


def test_default_specs_follow_the_paper_layout():
    specs = default_specs()
    assert [s.name for s in specs] == [f"soft-{i}" for i in range(1, 7)] + [f"stiff-{i}" for i in range(1, 7)]
    assert all(s.seconds is None for s in specs)
    assert len({s.seed for s in specs}) == 12
    assert default_specs() == specs  # deterministic
    assert [s.seed for s in default_specs(seed=1)] != [s.seed for s in specs]
    odd = default_specs(episodes=5, seconds=30.0)
    assert [s.session for s in odd] == ["soft"] * 3 + ["stiff"] * 2
    assert all(s.seconds == 30.0 for s in odd)
    stiff = default_specs(session="stiff")
    assert len(stiff) == 6 and {s.session for s in stiff} == {"stiff"}
    assert episode_seed(0, 3) == specs[3].seed
    with pytest.raises(ValueError, match="session"):
        default_specs(session="medium")
    with pytest.raises(ValueError, match="episodes"):
        default_specs(episodes=0)


def test_generate_in_process_writes_dataset_manifest_and_summary(tmp_path):
    specs = default_specs(episodes=3, seconds=5.0, seed=7)
    result = generate_dataset(tmp_path / "ds", specs, workers=1, episode_fn=fake_episode, progress=False)
    ds = load_dataset(tmp_path / "ds")
    assert ds.names == ["soft-1", "soft-2", "stiff-1"]
    assert [ds[i].metadata["seed"] for i in range(3)] == [s.seed for s in specs]
    assert all(ds[i].n_samples == 500 for i in range(3))
    assert result.robot_time_s == pytest.approx(3 * 4.99)
    manifest = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert manifest["info"]["specs"][2]["session"] == "stiff"
    assert "numpy" in manifest["info"]["versions"]
    for name in ("summary.json", "summary.md", "energy_spectrum.png"):
        assert (tmp_path / "ds" / name).is_file()
    assert result.summary["totals"]["n_episodes"] == 3


def test_parallel_generation_is_identical_to_serial(tmp_path):
    specs = default_specs(episodes=4, seconds=3.0, seed=3)
    generate_dataset(tmp_path / "serial", specs, workers=1, episode_fn=fake_episode, progress=False, summary=False)
    result = generate_dataset(
        tmp_path / "par", specs, workers=2, episode_fn=fake_episode, progress=False, summary=False, mp_context="fork"
    )
    assert result.workers == 2
    a, b = load_dataset(tmp_path / "serial"), load_dataset(tmp_path / "par")
    assert a.names == b.names
    pids = set()
    for i in range(len(a)):
        np.testing.assert_array_equal(a[i].wrench_raw, b[i].wrench_raw)
        np.testing.assert_array_equal(a[i].q, b[i].q)
        pids.add(b[i].metadata["worker_pid"])
    assert os.getpid() not in pids


def test_a_failing_episode_is_named_and_no_manifest_is_written(tmp_path):
    specs = default_specs(episodes=2, seconds=2.0)
    with pytest.raises(RuntimeError, match=r"episode 'stiff-1'.*physics diverged"):
        generate_dataset(tmp_path / "ds", specs, workers=1, episode_fn=failing_episode, progress=False)
    assert not (tmp_path / "ds" / "manifest.json").exists()
    with pytest.raises(RuntimeError, match=r"episode 'stiff-1'"):
        generate_dataset(
            tmp_path / "ds2", specs, workers=2, episode_fn=failing_episode, progress=False, mp_context="fork"
        )
    assert not (tmp_path / "ds2" / "manifest.json").exists()


def test_spec_validation(tmp_path):
    with pytest.raises(ValueError, match="unique"):
        generate_dataset(tmp_path, [EpisodeSpec("a", "soft", 1), EpisodeSpec("a", "soft", 2)], episode_fn=fake_episode)
    with pytest.raises(ValueError, match="no episodes"):
        generate_dataset(tmp_path, [], episode_fn=fake_episode)


def test_cli_simulate_parses_the_kept_options(monkeypatch, tmp_path, capsys):
    import fdn_env.generate as generate

    calls = {}
    real_generate = generate.generate_dataset

    def fake_generate(directory, specs, workers=None, progress=True, summary=True, info=None, **kwargs):
        calls.update(directory=directory, specs=specs, workers=workers, progress=progress)
        return real_generate(directory, specs, workers=1, episode_fn=fake_episode, progress=False)

    monkeypatch.setattr(generate, "generate_dataset", fake_generate)
    from fdn_env.cli import main

    out = tmp_path / "sim"
    code = main(
        ["simulate", "--out", str(out), "--episodes", "2", "--session", "stiff", "--seconds", "3", "--seed", "5",
         "--workers", "1", "--no-progress"]
    )
    assert code == 0
    assert calls["workers"] == 1 and calls["progress"] is False
    assert [s.name for s in calls["specs"]] == ["stiff-1", "stiff-2"]
    assert calls["specs"] == default_specs(episodes=2, session="stiff", seconds=3.0, seed=5)
    printed = capsys.readouterr().out
    assert "wrote 2 episodes" in printed and "| stiff-2 | stiff |" in printed
    assert load_dataset(out).names == ["stiff-1", "stiff-2"]


def test_default_episode_function_is_the_simulator(tmp_path):
    """End to end with the real simulator: tiny episodes, one process."""
    specs = default_specs(episodes=2, seconds=0.5, seed=1)
    result = generate_dataset(tmp_path / "sim", specs, workers=1, progress=False)
    ds = load_dataset(tmp_path / "sim")
    assert ds.names == ["soft-1", "stiff-1"]
    ep = ds[1]
    assert ep.metadata["session"] == "stiff" and ep.metadata["seed"] == specs[1].seed
    assert ep.n_samples == 50 and "wrench_true_base" in ep.extras
    assert result.summary["totals"]["n_samples"] == 100


def test_simulator_fingerprint_is_stable_and_recorded(tmp_path):
    """The demo reuses a dataset only if it came from the same simulator build; the manifest records that build."""
    import json

    from fdn_env.generate import EpisodeSpec, generate_dataset, simulator_fingerprint

    first = simulator_fingerprint()
    assert first == simulator_fingerprint() and len(first) == 16
    generate_dataset(
        tmp_path, [EpisodeSpec("soft-1", "soft", 1, None)], workers=1, episode_fn=_fingerprint_fake, progress=False,
        summary=False,
    )
    info = json.loads((tmp_path / "manifest.json").read_text())["info"]
    assert info["simulator_fingerprint"] == first


def _fingerprint_fake(seed, session, seconds):
    from estimator.testing import synthetic_episode

    return synthetic_episode(n_samples=300, seed=seed, session=session, name=f"{session}-1")


def test_simulate_cli_records_the_load_pressure_on_request(tmp_path):
    """``fdn simulate --actuation-signal load`` runs the real simulator in worker processes (the episode function is
    a picklable partial) and every episode says what its ``u`` is."""
    from fdn_env.cli import main

    out = tmp_path / "load"
    code = main(["simulate", "--out", str(out), "--episodes", "2", "--seconds", "0.5", "--workers", "2",
                 "--actuation-signal", "load", "--no-progress", "--no-summary"])
    assert code == 0
    ds = load_dataset(out)
    assert [ds[i].metadata["u_kind"] for i in range(len(ds))] == ["load_pressure_pa"] * 2


def test_simulate_cli_sim_config_changes_the_physics_and_is_recorded(tmp_path, capsys):
    """``fdn simulate --sim-config JSON`` simulates every episode with those SimConfig fields (here the drum pose
    that is not the default: another cut) and records them in the manifest; a bad field or a contradicting
    ``--actuation-signal`` is a usage error naming it, and nothing is written."""
    import hashlib

    from fdn_env.cli import main
    from fdn_env.sim import DRUM_POSITIONS, SimConfig

    other = next(p for p in DRUM_POSITIONS if p != SimConfig().drum_position)

    def run(out, *extra):
        return main(["simulate", "--out", str(out), "--episodes", "1", "--session", "stiff", "--seconds", "1.0",
                     "--workers", "1", "--no-progress", "--no-summary", *extra])

    def digest(out):
        return hashlib.sha256((out / "stiff-1.episode.safetensors").read_bytes()).hexdigest()

    assert run(tmp_path / "default") == 0
    assert run(tmp_path / "other", "--sim-config", json.dumps({"drum_position": other})) == 0
    info = json.loads((tmp_path / "other" / "manifest.json").read_text())["info"]
    assert info["sim_config"] == {"drum_position": other}
    assert "sim_config" not in json.loads((tmp_path / "default" / "manifest.json").read_text())["info"]
    assert digest(tmp_path / "other") != digest(tmp_path / "default")
    capsys.readouterr()
    assert run(tmp_path / "bad", "--sim-config", '{"drum_position": "next"}') == 2
    assert "drum_position" in capsys.readouterr().err
    assert run(tmp_path / "bad", "--sim-config", '{"actuation_signal": "differential"}',
               "--actuation-signal", "load") == 2
    assert "contradicts" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
