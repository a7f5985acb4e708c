"""The shipped default estimator (``estimator.load("default")``, package data ``estimator/weights/default``)."""

from __future__ import annotations

import numpy as np
import pytest

import estimator
from configs import load_yaml
from estimator.checkpoint import CheckpointError, load_checkpoint, read_checkpoint_json
from estimator.weights import DEFAULT_CHECKPOINT_DIR

pytestmark = pytest.mark.skipif(not (DEFAULT_CHECKPOINT_DIR / "checkpoint.json").is_file(),
                                reason="the default checkpoint is not installed")

#: TrainConfig fields that describe where a run read and wrote, not how it trained
_RUN_LOCAL = {"data_dir", "out_dir", "profile", "num_threads", "progress", "device"}


def test_default_loads_offline_validated_and_forecasts_in_physical_units():
    forecaster = estimator.load("default")
    history = np.zeros((forecaster.seq_len, forecaster.n_inputs))
    fc = forecaster.forecast(history)
    assert fc.mean.shape == (1, forecaster.pred_len, 6) and np.isfinite(fc.mean).all()
    assert (fc.std > 0).all()  # the probabilistic head is shipped
    assert load_checkpoint("default").directory == DEFAULT_CHECKPOINT_DIR


def test_shipped_checkpoint_was_trained_by_the_documented_command():
    """README/configs: ``fdn train ... --profile quick --config configs/estimator/train_ship.yaml``."""
    meta = read_checkpoint_json("default")
    trained = meta["train_state"]["train_config"]
    documented = load_yaml("estimator/train_ship.yaml")
    for key, value in documented.items():
        assert trained[key] == value, key
    quick = load_yaml("estimator/train_quick.yaml")
    steps = trained["epochs"] * trained["max_steps_per_epoch"]
    assert steps > quick["epochs"] * quick["max_steps_per_epoch"]  # stronger than the quick profile
    assert meta["train_state"]["step"] == steps
    # the paper's rule on the default dataset: soft shortest + longest, stiff most extreme + longest
    assert set(meta["train_state"]["split"]["test"]) == {"soft-1", "soft-4", "stiff-3", "stiff-4"}


def test_the_previous_physics_estimator_stays_shipped_for_the_figures_that_name_it():
    """``--checkpoint previous`` (README: the sections measured before the drum-pose fix) opens the estimator trained
    on that physics' dataset by the same command: another model than the default, the same configuration."""
    previous, default = read_checkpoint_json("previous"), read_checkpoint_json("default")
    for key in load_yaml("estimator/train_ship.yaml"):
        assert previous["train_state"]["train_config"][key] == default["train_state"]["train_config"][key], key
    assert set(previous["train_state"]["split"]["test"]) == {"soft-1", "soft-4", "stiff-3", "stiff-6"}
    assert (DEFAULT_CHECKPOINT_DIR.with_name("previous") / "model.safetensors").read_bytes() != (
        DEFAULT_CHECKPOINT_DIR / "model.safetensors").read_bytes()
    assert load_checkpoint("previous").directory == DEFAULT_CHECKPOINT_DIR.with_name("previous")


def test_shipped_checkpoint_is_small_and_has_no_optimizer_state():
    files = sorted(p.name for p in DEFAULT_CHECKPOINT_DIR.iterdir())
    assert files == ["checkpoint.json", "model.safetensors"]
    assert sum((DEFAULT_CHECKPOINT_DIR / f).stat().st_size for f in files) <= 8_000_000


def test_tampered_copy_of_the_shipped_checkpoint_is_refused(tmp_path):
    import json
    import shutil

    copy = tmp_path / "ckpt"
    shutil.copytree(DEFAULT_CHECKPOINT_DIR, copy)
    doc = json.loads((copy / "checkpoint.json").read_text())
    doc["norm_stats"]["std_o"][0] *= 10.0
    (copy / "checkpoint.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="std_o|norm_stats"):
        load_checkpoint(copy)


def test_default_refuses_to_score_load_pressure_episodes(tmp_path):
    """The shipped FDN learned differential pressure: evaluating it on episodes recorded with the load pressure is
    refused before any scoring, naming both signals."""
    import functools

    from estimator.evaluate import evaluate_checkpoint
    from fdn_env.dataset import simulate_episode
    from fdn_env.generate import EpisodeSpec, generate_dataset

    assert estimator.load("default").u_kind == "differential_pressure_pa"
    split = read_checkpoint_json("default")["train_state"]["split"]["test"]  # its test split
    names = [(n, n.split("-")[0]) for n in split]
    specs = [EpisodeSpec(n, s, 10 + i, 0.3) for i, (n, s) in enumerate(names)]
    fn = functools.partial(simulate_episode, config={"actuation_signal": "load"})
    generate_dataset(tmp_path / "load", specs, workers=1, episode_fn=fn, progress=False, summary=False)
    with pytest.raises(ValueError, match="differential_pressure_pa.*load_pressure_pa"):
        evaluate_checkpoint("default", tmp_path / "load", progress=False)
