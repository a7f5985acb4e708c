"""estimator.models.baselines: authors' parameter counts, every baseline trains with the one trainer and its loss
falls, checkpoints load through estimator.load and stream through the online estimator."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import estimator
from estimator.data import EpisodeArrays, WindowDataset, compute_norm_stats
from estimator.models.baselines.base import AbsoluteInputs, absolute_position_stats
from estimator.models.registry import BASELINES, MODEL_SPECS, build_model, get_spec
from estimator.signal import preprocess_episode
from estimator.testing import synthetic_episode
from estimator.train import TrainConfig, train

#: the authors' parameter counts (reference digest §1.10, measured on their code)
AUTHORS_PARAMS = {"minn": 3_974, "rbf": 868, "lstm": 80_902, "cnn": 81_766, "lstm_ed": 151_814,
                  "transformer": 680_838, "patchtst": 470_266, "patchtst_gaussian": 534_366, "itransformer": 422_778}

TINY = {
    "minn": {"d_model": 16}, "rbf": {"n_kernels": 8}, "gpr": {"num_inducing": 16}, "lstm": {"d_model": 16},
    "cnn": {"conv_channels": [8, 8, 4], "conv_kernels": [3, 3, 3]}, "lstm_ed": {"d_model": 16},
    "transformer": {"d_model": 16, "n_heads": 2, "d_ff": 32, "e_layers": 1},
    "patchtst": {"d_model": 16, "n_heads": 2, "d_ff": 32, "e_layers": 1},
    "patchtst_gaussian": {"d_model": 16, "n_heads": 2, "d_ff": 32, "e_layers": 1},
    "itransformer": {"d_model": 16, "n_heads": 2, "d_ff": 32, "e_layers": 1},
}


@pytest.fixture(scope="module")
def episodes() -> list[EpisodeArrays]:
    out = []
    for i in range(4):
        ep = synthetic_episode(700, seed=i, session="soft" if i < 2 else "stiff", name=f"ep{i}")
        p = preprocess_episode(ep)
        out.append(EpisodeArrays(f"ep{i}", ep.metadata["session"], p.x, p.wrench, p.u_offset))
    return out


@pytest.mark.parametrize("name", sorted(AUTHORS_PARAMS))
def test_authors_parameter_counts(name: str) -> None:
    spec = get_spec(name)
    model = build_model(name, spec.load_config(), seed=0)
    assert sum(p.numel() for p in model.parameters()) == AUTHORS_PARAMS[name]


def test_patchtst_counts_are_the_authors() -> None:
    for name, count in (("patchtst", 470_266), ("patchtst_gaussian", 534_366)):
        model = build_model(name, get_spec(name).load_config())
        assert sum(p.numel() for p in model.parameters()) == count


def test_gpr_counts_the_cholesky_lower_triangle() -> None:
    model = build_model("gpr", get_spec("gpr").load_config({}, {"num_inducing": 8}))
    full = sum(p.numel() for p in model.parameters())
    assert model.parameter_count() == full - 6 * (8 * 8 - 8 * 9 // 2)


def test_every_baseline_has_a_shipped_yaml_and_registry_entry() -> None:
    assert len(BASELINES) == 10 and set(TINY) == set(BASELINES)
    for name in MODEL_SPECS:
        get_spec(name).load_config()  # strict: unknown keys in a shipped YAML would raise


def test_absolute_inputs_rebuild_q_from_dq_and_q0(episodes: list[EpisodeArrays]) -> None:
    stats = compute_norm_stats(episodes)
    q_mean, q_std = absolute_position_stats(episodes)
    layer = AbsoluteInputs(6)
    layer.set_stats(stats, q_mean, q_std)
    x = np.asarray(episodes[0].x[:100], dtype=np.float64)
    xn = torch.as_tensor(stats.normalize_inputs(x), dtype=torch.float32)[None]
    out = layer(xn)[0].numpy()
    q = x[:, :6] + x[:, 24:]
    np.testing.assert_allclose(out[:, :6], (q - q_mean) / q_std, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(out[:, 6:], xn[0, :, 6:24].numpy(), rtol=1e-6)


@pytest.mark.parametrize("name", BASELINES)
def test_baseline_trains_with_the_one_trainer_and_its_loss_falls(name: str, episodes, tmp_path) -> None:
    torch.set_num_threads(1)
    cfg = TrainConfig(model=name, model_overrides=TINY[name], out_dir=str(tmp_path / name), epochs=4, batch_size=32,
                      window_stride=2, lr=1e-2, max_steps_per_epoch=12, progress=False, tensorboard=False,
                      figure=False, evaluate=False, num_threads=1, test_episodes=["ep3"])
    result = train(cfg, episodes=episodes)
    losses = [h["loss"] for h in result.history]
    assert losses[-1] < losses[0], losses
    # the checkpoint loads through estimator.load and forecasts with the documented shapes
    fc = estimator.load(result.checkpoint)
    assert type(fc.model).__name__ == get_spec(name).class_name
    x = np.asarray(episodes[3].x[:100])
    out = fc.forecast(x)
    assert out.mean.shape == (1, 100, 6) and np.isfinite(out.mean).all()
    assert (out.std > 0).all() == fc.probabilistic
    if get_spec(name).kind in ("point", "seq2point"):  # estimate of W_t held over the horizon
        np.testing.assert_allclose(out.mean[0], np.broadcast_to(out.mean[0, :1], (100, 6)), rtol=1e-6)


def test_gpr_elbo_uses_the_true_number_of_training_samples(episodes) -> None:
    stats = compute_norm_stats(episodes[:3])
    windows = WindowDataset(episodes[:3], stats, 100, 100, stride=1)
    model = build_model("gpr", get_spec("gpr").load_config(None, {"num_inducing": 16}), seed=0)
    model.set_input_stats(stats, *absolute_position_stats(episodes[:3]))
    model.prepare_training(windows, seed=0)
    assert model.num_data == len(windows) > 1000  # not the 16 initialisation samples
    points = model.gp.variational_strategy.base_variational_strategy.inducing_points
    assert torch.equal(points[0], points[5])  # every task starts from the same training samples


def test_gpr_is_scored_both_ways(episodes, tmp_path) -> None:
    cfg = TrainConfig(model="gpr", model_overrides={"num_inducing": 16}, out_dir=str(tmp_path / "g"), epochs=1,
                      batch_size=32, window_stride=5, max_steps_per_epoch=3, progress=False, tensorboard=False,
                      figure=False, evaluate=False, num_threads=1, test_episodes=["ep3"])
    ckpt = train(cfg, episodes=episodes).checkpoint
    prob = estimator.load(ckpt)
    det = estimator.load(ckpt, probabilistic=False)
    x = np.asarray(episodes[3].x[:100])
    a, b = prob.forecast(x), det.forecast(x)
    np.testing.assert_allclose(a.mean, b.mean)
    assert prob.probabilistic and (a.std > 0).all()
    assert not det.probabilistic and np.all(b.std == 0)


def test_point_baseline_streams_through_the_online_estimator(episodes, tmp_path) -> None:
    from estimator.online import StreamingEstimator

    cfg = TrainConfig(model="minn", model_overrides={"d_model": 8}, out_dir=str(tmp_path / "m"), epochs=1,
                      batch_size=32, window_stride=5, max_steps_per_epoch=3, progress=False, tensorboard=False,
                      figure=False, evaluate=False, num_threads=1, test_episodes=["ep3"])
    fc = estimator.load(train(cfg, episodes=episodes).checkpoint)
    online = StreamingEstimator(fc, n_streams=2, t_delay_s=0.1)
    rng = np.random.default_rng(0)
    for k in range(120):
        est = online.update(0.1 * np.sin(0.01 * k) + 0.01 * rng.normal(size=(2, 6)), 1e5 * rng.normal(size=(2, 6)))
    assert est.warm.all() and np.isfinite(est.mean).all() and np.all(est.std == 0)


def test_baselines_refuse_wrong_shapes_and_masks() -> None:
    model = build_model("minn", get_spec("minn").load_config())
    with pytest.raises(ValueError, match=r"\(B, 100, 30\)"):
        model(torch.zeros(2, 30, 100))
    with pytest.raises(ValueError, match="channel masks"):
        model(torch.zeros(2, 100, 30), torch.zeros(2, 30, dtype=torch.bool))
    with pytest.raises(KeyError, match="bogus"):
        get_spec("minn").load_config(None, {"bogus": 1})


def test_a_baseline_checkpoint_is_a_wrench_source(episodes, tmp_path) -> None:
    from estimator.sources import FDNSource

    cfg = TrainConfig(model="patchtst_gaussian", model_overrides=TINY["patchtst_gaussian"],
                      out_dir=str(tmp_path / "pg"), epochs=1, batch_size=32, window_stride=5, max_steps_per_epoch=3,
                      progress=False, tensorboard=False, figure=False, evaluate=False, num_threads=1,
                      test_episodes=["ep3"])
    source = FDNSource(str(train(cfg, episodes=episodes).checkpoint), n_streams=2, horizons_s=(0.1, 1.0),
                       static_s=0.0)
    rng = np.random.default_rng(1)
    for k in range(110):
        est = source.update(0.1 * np.sin(0.01 * k) + 0.01 * rng.normal(size=(2, 6)), 1e5 * rng.normal(size=(2, 6)))
    assert est.mean.shape == (2, 2, 6) and est.valid.all() and (est.std > 0).all()
