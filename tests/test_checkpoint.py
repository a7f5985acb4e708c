"""estimator.checkpoint: safetensors + JSON round trip, validation against the config, no pickle."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from estimator.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_training_state,
    save_checkpoint,
)
from estimator.data import NormStats
from estimator.models.fdn import FDN
from estimator.models.fdn_config import FDNConfig

TINY = FDNConfig(d_model=16, d_ff=32, n_heads=2, e_layers=1, n_filters=4)


def _stats() -> NormStats:
    rng = np.random.default_rng(0)
    return NormStats(rng.normal(size=30), rng.uniform(0.5, 2, 30), rng.normal(size=6), rng.uniform(1, 9, 6))


def _save(tmp_path: Path, with_optimizer: bool = False) -> tuple[Path, FDN]:
    model = FDN(TINY, seed=1)
    opt = sched = None
    if with_optimizer:
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=1e-3, total_steps=10)
        out = model(torch.randn(2, 100, 30), sample=False)
        (out.trend.square().mean() + out.mu.square().mean()).backward()
        opt.step()
        sched.step()
    path = save_checkpoint(tmp_path / "ck", model, TINY, _stats(), {"epoch": 1, "step": 1}, opt, sched)
    return path, model


def test_round_trip_restores_weights_config_and_stats(tmp_path: Path) -> None:
    path, model = _save(tmp_path)
    ckpt = load_checkpoint(path)
    assert ckpt.config == TINY
    for k, v in model.state_dict().items():
        torch.testing.assert_close(ckpt.model.state_dict()[k], v, rtol=0, atol=0)
    np.testing.assert_array_equal(ckpt.norm_stats.std_o, _stats().std_o)
    meta = json.loads((path / "checkpoint.json").read_text())
    assert meta["package_version"] and meta["train_state"]["epoch"] == 1
    assert meta["n_parameters"] == sum(p.numel() for p in model.parameters())
    x = torch.randn(3, 100, 30)
    model.eval()
    torch.testing.assert_close(ckpt.model(x, sample=False).trend, model(x, sample=False).trend)
    assert not ckpt.model.training


def test_loading_never_unpickles(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path, _ = _save(tmp_path, with_optimizer=True)

    def refuse(*args, **kwargs):
        raise AssertionError("pickle/torch.load used")

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(torch, "load", refuse)
    ckpt = load_checkpoint(path)
    opt = torch.optim.Adam(ckpt.model.parameters(), lr=1e-3)
    load_training_state(path, ckpt.model, opt)
    for f in path.iterdir():  # nothing but JSON and safetensors
        assert f.suffix in (".json", ".safetensors"), f


def test_tampered_weights_are_refused(tmp_path: Path) -> None:
    path, _ = _save(tmp_path)
    weights = load_file(str(path / "model.safetensors"))
    key = sorted(weights)[0]
    weights[key] = weights[key] + 1.0
    save_file(weights, str(path / "model.safetensors"))
    with pytest.raises(CheckpointError, match=r"model\.safetensors.*sha256"):
        load_checkpoint(path)


def _rewrite_weights_and_hash(path: Path, weights: dict) -> None:
    import hashlib

    save_file(weights, str(path / "model.safetensors"))
    meta = json.loads((path / "checkpoint.json").read_text())
    meta["files"]["model.safetensors"]["sha256"] = hashlib.sha256((path / "model.safetensors").read_bytes()).hexdigest()
    (path / "checkpoint.json").write_text(json.dumps(meta))


def test_shape_dtype_and_name_mismatches_name_file_and_key(tmp_path: Path) -> None:
    path, _ = _save(tmp_path)
    original = load_file(str(path / "model.safetensors"))
    key = next(k for k, v in original.items() if v.ndim == 2)

    bad = dict(original)
    bad[key] = torch.zeros(bad[key].shape[0] + 1, bad[key].shape[1])
    _rewrite_weights_and_hash(path, bad)
    with pytest.raises(CheckpointError, match=rf"model\.safetensors \[key '{key}'\]: shape"):
        load_checkpoint(path)

    bad = dict(original)
    bad[key] = bad[key].double()
    _rewrite_weights_and_hash(path, bad)
    with pytest.raises(CheckpointError, match=rf"\[key '{key}'\]: dtype F64"):
        load_checkpoint(path)

    bad = dict(original)
    bad.pop(key)
    _rewrite_weights_and_hash(path, bad)
    with pytest.raises(CheckpointError, match=rf"\[key '{key}'\]: tensor missing"):
        load_checkpoint(path)

    bad = dict(original)
    bad["surprise.weight"] = torch.zeros(2)
    _rewrite_weights_and_hash(path, bad)
    with pytest.raises(CheckpointError, match=r"\[key 'surprise.weight'\]: tensor not in the config"):
        load_checkpoint(path)


def test_config_that_disagrees_with_weights_is_refused(tmp_path: Path) -> None:
    path, _ = _save(tmp_path)
    meta = json.loads((path / "checkpoint.json").read_text())
    meta["model_config"]["d_model"] = 32  # weights were saved for 16
    meta["model_config"]["d_ff"] = 64
    (path / "checkpoint.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"model\.safetensors \[key '.*'\]: shape"):
        load_checkpoint(path)
    meta["model_config"]["not_a_field"] = 1
    (path / "checkpoint.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"checkpoint\.json \[key 'model_config'\].*not_a_field"):
        load_checkpoint(path)


def test_malformed_json_and_wrong_format_are_refused(tmp_path: Path) -> None:
    path, _ = _save(tmp_path)
    good = (path / "checkpoint.json").read_text()
    (path / "checkpoint.json").write_text(good[: len(good) // 2])
    with pytest.raises(CheckpointError, match=r"checkpoint\.json: not valid JSON"):
        load_checkpoint(path)
    meta = json.loads(good)
    meta["format"] = "something-else"
    (path / "checkpoint.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"\[key 'format'\]"):
        load_checkpoint(path)
    shutil.rmtree(path)
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(path)


def test_truncated_weights_file_is_refused(tmp_path: Path) -> None:
    path, _ = _save(tmp_path)
    data = (path / "model.safetensors").read_bytes()
    (path / "model.safetensors").write_bytes(data[:100])
    with pytest.raises(CheckpointError, match=r"model\.safetensors"):
        load_checkpoint(path)


def test_optimizer_and_scheduler_state_round_trip(tmp_path: Path) -> None:
    torch.manual_seed(0)
    path, model = _save(tmp_path, with_optimizer=True)
    rng_after_save = torch.get_rng_state()
    ckpt = load_checkpoint(path)
    opt = torch.optim.Adam(ckpt.model.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=1e-3, total_steps=10)
    torch.manual_seed(123)
    state = load_training_state(path, ckpt.model, opt, sched)
    assert state == {"epoch": 1, "step": 1}
    assert torch.equal(torch.get_rng_state(), rng_after_save)
    assert sched.last_epoch == 1 and opt.param_groups[0]["lr"] == pytest.approx(sched.get_last_lr()[0])
    name_of = {id(p): n for n, p in ckpt.model.named_parameters()}
    saved = load_file(str(path / "optimizer.safetensors"))
    for p, st in opt.state.items():
        torch.testing.assert_close(st["exp_avg"], saved[f"state/{name_of[id(p)]}/exp_avg"])
    # a checkpoint without optimizer state cannot resume
    plain, _ = _save(tmp_path / "plain")
    with pytest.raises(CheckpointError, match="no optimizer state"):
        load_training_state(plain, ckpt.model, opt)
