"""Checkpoint and episode-file safety: checkpoint.json is sealed by the weights, files vs directories, umask-respecting
atomic writes, and the Forecaster's single-history shape contract."""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path

import numpy as np
import pytest

from estimator.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from estimator.data import NormStats
from estimator.episodes import save_dataset, save_episode
from estimator.forecaster import Forecaster
from estimator.models.fdn import FDN
from estimator.models.fdn_config import FDNConfig
from estimator.testing import synthetic_episode

TINY = FDNConfig(d_model=16, d_ff=32, n_heads=2, e_layers=1, n_filters=4)


def _stats() -> NormStats:
    rng = np.random.default_rng(0)
    return NormStats(rng.normal(size=30), rng.uniform(0.5, 2, 30), rng.normal(size=6), rng.uniform(1, 9, 6))


def _save(tmp_path: Path) -> Path:
    return save_checkpoint(tmp_path / "ck", FDN(TINY, seed=1), TINY, _stats(), {"epoch": 1, "split": {"test": ["a"]}})


def _edit(path: Path, change) -> None:  # noqa: ANN001
    meta = json.loads((path / "checkpoint.json").read_text())
    change(meta)
    (path / "checkpoint.json").write_text(json.dumps(meta, indent=1))


def test_untampered_checkpoint_loads(tmp_path: Path) -> None:
    ckpt = load_checkpoint(_save(tmp_path))
    np.testing.assert_allclose(ckpt.norm_stats.std_o, _stats().std_o, rtol=1e-6)


@pytest.mark.parametrize(("field", "change"), [
    ("norm_stats.std_o[0]", lambda m: m["norm_stats"]["std_o"].__setitem__(0, m["norm_stats"]["std_o"][0] * 10)),
    ("model_config.fs_hz", lambda m: m["model_config"].__setitem__("fs_hz", 200)),
    ("model_config.cutoff_hz", lambda m: m["model_config"].__setitem__("cutoff_hz", 2.0)),
    ("train_state.split.test[0]", lambda m: m["train_state"]["split"].__setitem__("test", ["b"])),
])
def test_tampered_checkpoint_json_is_refused_naming_the_field(tmp_path: Path, field: str, change) -> None:  # noqa: ANN001
    path = _save(tmp_path)
    _edit(path, change)
    with pytest.raises(CheckpointError, match=r"checkpoint\.json \[key '" + re.escape(field) + r"'\].*modified"):
        load_checkpoint(path)


def test_weights_without_the_integrity_record_are_refused(tmp_path: Path) -> None:
    from safetensors.torch import load_file, save_file

    from estimator.checkpoint import _sha256

    path = _save(tmp_path)
    save_file(load_file(str(path / "model.safetensors")), str(path / "model.safetensors"))  # no header metadata
    _edit(path, lambda m: m["files"]["model.safetensors"].__setitem__("sha256", _sha256(path / "model.safetensors")))
    with pytest.raises(CheckpointError, match="no integrity record"):
        load_checkpoint(path)


def test_a_file_given_for_the_checkpoint_directory_says_so(tmp_path: Path) -> None:
    path = _save(tmp_path)
    with pytest.raises(CheckpointError, match=r"model\.safetensors: is a file, but a checkpoint is a directory.*ck"):
        load_checkpoint(path / "model.safetensors")
    other = tmp_path / "notes.txt"
    other.write_text("x")
    with pytest.raises(CheckpointError, match="is a file") as info:
        load_checkpoint(other)
    assert "not found" not in str(info.value)
    assert load_checkpoint(path / "checkpoint.json").directory == path  # the JSON itself is accepted
    with pytest.raises(CheckpointError, match="directory not found"):
        load_checkpoint(tmp_path / "missing")


@pytest.fixture()
def umask_022():
    old = os.umask(0o022)
    yield 0o644
    os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_checkpoint_files_respect_the_umask(tmp_path: Path, umask_022: int) -> None:
    import torch

    model = FDN(TINY, seed=1)
    opt = torch.optim.Adam(model.parameters())
    path = save_checkpoint(tmp_path / "ck", model, TINY, _stats(), {}, opt)
    for name in ("checkpoint.json", "model.safetensors", "optimizer.safetensors", "optimizer.json"):
        assert _mode(path / name) == umask_022, name


def test_episode_and_manifest_files_respect_the_umask(tmp_path: Path, umask_022: int) -> None:
    ep = synthetic_episode(300, seed=0, name="e0")
    file = save_episode(ep, tmp_path / "single")
    assert _mode(file) == umask_022
    save_dataset([ep], tmp_path / "ds")
    for f in (tmp_path / "ds").iterdir():
        assert _mode(f) == umask_022, f.name
    os.umask(0o077)
    assert _mode(save_episode(ep, tmp_path / "private")) == 0o600


def test_forecast_of_one_history_is_a_batch_of_one(tmp_path: Path) -> None:
    fc = Forecaster(FDN(TINY, seed=1), TINY, _stats())
    x = np.random.default_rng(0).normal(size=(100, 30))
    out = fc.forecast(x)
    assert out.mean.shape == (1, 100, 6) and out.std.shape == (1, 100, 6)
    assert out.at(9).mean.shape == (1, 6)
    np.testing.assert_allclose(out.mean, fc.forecast(x[None]).mean, rtol=1e-6)


def test_transposed_history_gets_a_clear_shape_error() -> None:
    fc = Forecaster(FDN(TINY, seed=1), TINY, _stats())
    with pytest.raises(ValueError, match=r"\(L, 5n\) = \(100, 30\).*got \(1, 30, 100\).*transposed"):
        fc.forecast(np.zeros((30, 100)))
    with pytest.raises(ValueError, match=r"\(B, L, 5n\) = \(B, 100, 30\)"):
        fc.forecast(np.zeros((2, 100, 29)))
