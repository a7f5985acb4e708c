"""The Ray backend of dataset generation (``generate_dataset(backend="ray")``, ``fdn simulate --backend ray``).

Run on a local ``ray.init(num_cpus=2)``; skipped where Ray is not installed (``pip install "fdn-env[ray]"``).

What must be identical between the backends, and is compared here: every episode file, byte for byte (the
episode writer canonicalises the safetensors header, whose metadata safetensors writes in a per-process random
order), and the manifest minus the wall times (``wall_s``) and ``backend``.
"""

from __future__ import annotations

import json
import os
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from estimator.episodes import EPISODE_SUFFIX, load_dataset
from estimator.testing import synthetic_episode
from fdn_env.generate import EpisodeSpec, default_specs, generate_dataset


def test_unknown_backend_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        generate_dataset(tmp_path, default_specs(episodes=1, seconds=1.0), backend="dask", progress=False)


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    # this module's fake episode function travels to the workers by value (they cannot import the test module)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    if started:
        ray.shutdown()


def episode_file_parts(path: Path) -> tuple[int, dict, bytes]:
    """(header length, parsed header, data section bytes) of a safetensors file."""
    blob = path.read_bytes()
    (n,) = struct.unpack("<Q", blob[:8])
    return n, json.loads(blob[8:8 + n]), blob[8 + n:]


def manifest_without_timings(directory: Path) -> dict:
    document = json.loads((directory / "manifest.json").read_text())
    for entry in document["episodes"]:
        entry.pop("wall_s")
    for key in ("wall_s", "backend"):
        document["info"].pop(key)
    return document


def test_ray_backend_writes_the_process_backends_episodes(ray_local, tmp_path):
    specs = default_specs(episodes=2, seconds=2.0, seed=4)  # soft-1, stiff-1 on the real simulator
    generate_dataset(tmp_path / "process", specs, workers=2, progress=False, summary=False)
    result = generate_dataset(tmp_path / "ray", specs, progress=False, summary=False, backend="ray")
    assert result.workers == 2  # the local instance's two CPUs
    files = sorted(p.name for p in (tmp_path / "process").glob(f"*{EPISODE_SUFFIX}"))
    assert files == sorted(p.name for p in (tmp_path / "ray").glob(f"*{EPISODE_SUFFIX}")) and len(files) == 2
    for name in files:
        n_p, header_p, data_p = episode_file_parts(tmp_path / "process" / name)
        n_r, header_r, data_r = episode_file_parts(tmp_path / "ray" / name)
        assert data_r == data_p, f"{name}: tensor bytes differ between the backends"
        assert (n_r, header_r) == (n_p, header_p), f"{name}: headers differ"
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "process" / name).read_bytes(), name
    assert manifest_without_timings(tmp_path / "ray") == manifest_without_timings(tmp_path / "process")
    info = json.loads((tmp_path / "ray" / "manifest.json").read_text())["info"]
    assert info["backend"] == "ray"


def fake_episode(seed: int, session: str, seconds: float | None = None):
    """A synthetic episode that records the process it was made in (``seconds`` long, default 1 s)."""
    episode = synthetic_episode(int(round(100 * (seconds or 1.0))), seed=seed, session=session)
    episode.metadata["worker_pid"] = os.getpid()
    return episode


def test_ray_backend_runs_tasks_in_ray_workers_and_limits_them(ray_local, tmp_path):
    specs = default_specs(episodes=3, seconds=1.0, seed=2)
    result = generate_dataset(
        tmp_path / "ds", specs, workers=1, episode_fn=fake_episode, progress=False, summary=False, backend="ray"
    )
    assert result.workers == 1
    ds = load_dataset(tmp_path / "ds")
    assert ds.names == ["soft-1", "soft-2", "stiff-1"]
    assert [ds[i].metadata["seed"] for i in range(3)] == [s.seed for s in specs]
    assert os.getpid() not in {ds[i].metadata["worker_pid"] for i in range(3)}
    reference = fake_episode(specs[2].seed, "stiff", 1.0)
    np.testing.assert_array_equal(ds[2].wrench_raw, reference.wrench_raw)


def test_ray_backend_failure_names_the_episode_and_writes_no_manifest(ray_local, tmp_path):
    specs = [EpisodeSpec("soft-1", "soft", 1, 0.5), EpisodeSpec("stiff-1", "stiff", 2, 0.01)]  # 0.01 s is refused
    with pytest.raises(RuntimeError, match="stiff-1") as info:
        generate_dataset(tmp_path / "ds", specs, progress=False, summary=False, backend="ray")
    assert "seconds must be > 0.05" in str(info.value)
    assert not (tmp_path / "ds" / "manifest.json").exists()


def test_cli_simulate_backend_ray(ray_local, tmp_path, capsys):
    from fdn_env.cli import main

    out = tmp_path / "sim"
    code = main(["simulate", "--out", str(out), "--episodes", "1", "--seconds", "1", "--backend", "ray",
                 "--no-progress", "--no-summary"])
    assert code == 0
    assert "ray backend" in capsys.readouterr().out
    assert json.loads((out / "manifest.json").read_text())["info"]["backend"] == "ray"
    assert load_dataset(out).names == ["soft-1"]
