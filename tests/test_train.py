"""estimator.train: profiles, a tiny end-to-end run, loss decrease, resume reproduces, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml
from safetensors.torch import load_file

from estimator.episodes import save_dataset
from estimator.testing import synthetic_episode
from estimator.train import TrainConfig, build_model_config, train

TINY = {"d_model": 16, "d_ff": 32, "n_heads": 2, "e_layers": 1, "n_filters": 4}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("train")
    episodes = [synthetic_episode(900, seed=i, session="soft" if i < 3 else "stiff", name=f"ep{i}") for i in range(6)]
    save_dataset(episodes, root / "data")
    (root / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    return root


def _cfg(root: Path, out: str, **kw) -> TrainConfig:
    base = dict(data_dir=str(root / "data"), out_dir=str(root / out), model_config=str(root / "tiny.yaml"),
                epochs=2, batch_size=16, window_stride=10, lr=1e-3, progress=False, tensorboard=False, figure=False,
                evaluate=False, num_threads=1)
    base.update(kw)
    return TrainConfig(**base)


def test_profiles_load_and_differ() -> None:
    quick = TrainConfig.from_profile("quick")
    paper = TrainConfig.from_profile("paper")
    assert (paper.epochs, paper.batch_size, paper.lr, paper.grad_clip, paper.window_stride) == (5, 64, 1e-4, 1.0, 1)
    assert quick.window_stride == 10 and quick.batch_size == 64
    assert TrainConfig.from_profile("quick", seed=3, epochs=None).seed == 3  # None = keep the profile's


def test_config_errors_name_the_field(tmp_path: Path) -> None:
    with pytest.raises(KeyError, match="bogus"):
        TrainConfig.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="batch_size"):
        TrainConfig(batch_size=0)
    with pytest.raises(KeyError, match="nope"):
        TrainConfig.from_profile("nope")
    with pytest.raises(KeyError, match="wo_everything"):
        build_model_config(TrainConfig(ablation="wo_everything", model_config=str(tmp_path / "x.yaml")))


def test_ablation_changes_the_model_config(dataset: Path) -> None:
    cfg = build_model_config(_cfg(dataset, "x", ablation="wo_reshead"))
    assert cfg.residual_head is False and cfg.d_model == 16


def test_tiny_run_writes_checkpoints_metrics_and_figure(dataset: Path) -> None:
    cfg = _cfg(dataset, "full", epochs=1, max_steps_per_epoch=3, evaluate=True, figure=True, tensorboard=True,
               eval_batch_size=256)
    result = train(cfg)
    out = Path(cfg.out_dir)
    assert result.checkpoint == out / "checkpoints" / "E1"
    assert (result.checkpoint / "model.safetensors").is_file() and (result.checkpoint / "optimizer.json").is_file()
    assert result.history[0]["step"] == 3
    metrics = json.loads((out / "metrics.json").read_text())
    for ms in ("100", "1000"):
        for key in ("wrmse", "prmse", "crps"):
            assert set(metrics["model"][ms][key]) == {"F", "T", "All"}
        assert metrics["constant_baseline"][ms]["n_samples"] == metrics["model"][ms]["n_samples"] > 0
    # every stride-1 window of the 4 test episodes is scored: 4 * (900 - 200 + 1)
    assert metrics["model"]["100"]["n_samples"] == 4 * 701
    assert (out / "reconstruction.png").stat().st_size > 1000
    state = json.loads((result.checkpoint / "checkpoint.json").read_text())["train_state"]
    assert set(state["split"]["test"]) == set(metrics["episodes"])


def test_loss_decreases_on_a_toy_problem(dataset: Path) -> None:
    torch.manual_seed(0)
    result = train(_cfg(dataset, "toy", epochs=4, window_stride=5, save_optimizer=False))
    losses = [h["loss"] for h in result.history]
    assert losses[-1] < 0.8 * losses[0], losses


def test_resume_reproduces_an_uninterrupted_run(dataset: Path) -> None:
    straight = train(_cfg(dataset, "straight", max_steps_per_epoch=4))
    # resume from epoch 1 of that run into a new output directory and finish epoch 2
    partial_dir = Path(straight.out_dir) / "checkpoints" / "E1"
    resumed = train(_cfg(dataset, "resumed", max_steps_per_epoch=4), resume=partial_dir)
    a = load_file(str(straight.checkpoint / "model.safetensors"))
    b = load_file(str(resumed.checkpoint / "model.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    assert resumed.history[-1]["step"] == straight.history[-1]["step"] == 8
    with pytest.raises(ValueError, match="schedule"):
        train(_cfg(dataset, "bad", max_steps_per_epoch=3), resume=partial_dir)


def test_cli_train_and_evaluate(dataset: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from estimator.commands import evaluate as eval_cmd
    from estimator.commands import train as train_cmd

    overrides = dataset / "over.yaml"
    overrides.write_text(yaml.safe_dump({"model_config": str(dataset / "tiny.yaml"), "max_steps_per_epoch": 2,
                                         "epochs": 1, "batch_size": 16, "tensorboard": False, "figure": False,
                                         "eval_delays_ms": [100], "eval_all_horizons": False}))
    import argparse

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    train_cmd.add_parser(sub)
    eval_cmd.add_parser(sub)
    args = parser.parse_args(["train", "--data", str(dataset / "data"), "--out", str(dataset / "cli"), "--profile",
                              "quick", "--config", str(overrides), "--seed", "1", "--no-progress"])
    assert train_cmd.run(args) == 0
    ckpt = dataset / "cli" / "checkpoints" / "E1"
    args = parser.parse_args(["evaluate", str(ckpt), "--data", str(dataset / "data"), "--delays-ms", "100",
                              "--no-progress", "--json"])
    assert eval_cmd.run(args) == 0
    printed = json.loads(capsys.readouterr().out.split("done: ")[-1].split("\n", 1)[1])
    assert set(printed["model"]) == {"100"}


def test_fine_tuning_starts_from_the_checkpoint_and_keeps_its_statistics(dataset: Path) -> None:
    from estimator.checkpoint import load_checkpoint
    from estimator.episodes import save_dataset as save

    source = train(_cfg(dataset, "pre", epochs=1, max_steps_per_epoch=3, save_optimizer=False))
    # a second dataset with other statistics (stiffer episodes, other seeds)
    other = [synthetic_episode(900, seed=50 + i, session="stiff", name=f"new{i}") for i in range(6)]
    save(other, dataset / "other")
    base = _cfg(dataset, "ft", epochs=1, max_steps_per_epoch=3, save_optimizer=False, lr=1e-12)
    base.data_dir = str(dataset / "other")
    tuned = train(TrainConfig(**{**base.to_dict(), "init_checkpoint": str(source.checkpoint)}))
    pre, ft = load_checkpoint(source.checkpoint), load_checkpoint(tuned.checkpoint)
    # statistics and model config are the checkpoint's, not the new data's
    assert ft.norm_stats.to_dict() == pre.norm_stats.to_dict()
    assert ft.config.to_dict() == pre.config.to_dict()
    fresh = train(TrainConfig(**{**base.to_dict(), "out_dir": str(dataset / "fresh")}))
    assert load_checkpoint(fresh.checkpoint).norm_stats.to_dict() != pre.norm_stats.to_dict()
    # with a vanishing learning rate the weights stay the checkpoint's (a fresh run's do not)
    a = load_file(str(source.checkpoint / "model.safetensors"))
    b = load_file(str(tuned.checkpoint / "model.safetensors"))
    c = load_file(str(fresh.checkpoint / "model.safetensors"))
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-6, atol=1e-8)
    assert any(not torch.allclose(a[k], c[k]) for k in a)
    state = json.loads((tuned.checkpoint / "checkpoint.json").read_text())["train_state"]
    assert state["init"]["checkpoint"] == str(source.checkpoint)


def test_fine_tuning_refuses_a_checkpoint_it_cannot_continue(dataset: Path) -> None:
    source = train(_cfg(dataset, "pre2", epochs=1, max_steps_per_epoch=2, save_optimizer=False))
    with pytest.raises(ValueError, match="ablation and model_overrides"):
        train(_cfg(dataset, "x1", init_checkpoint=str(source.checkpoint), ablation="wo_reshead"))
    with pytest.raises(ValueError, match="fine-tuning is implemented for FDN"):
        train(_cfg(dataset, "x2", init_checkpoint=str(source.checkpoint), model="lstm"))
    with pytest.raises((FileNotFoundError, ValueError), match="init_checkpoint.*missing"):
        train(_cfg(dataset, "x3", init_checkpoint=str(dataset / "missing")))
