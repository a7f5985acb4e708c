"""FDN model: config, shapes, parameter counts, ablation switches, filters, masking, fast path, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from estimator.models import ABLATIONS, FDN, FDNConfig, FDNOutput, count_parameters, describe
from estimator.models.layers.fpf import FrequencyPassFilter
from estimator.models.layers.revin import revin_normalize

torch.set_num_threads(1)

B = 3


@pytest.fixture(scope="module")
def x6() -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return torch.randn(B, 100, 30, generator=g) * 2.0 + 0.3


def _x7(batch: int = B, seed: int = 1) -> torch.Tensor:
    return torch.randn(batch, 100, 35, generator=torch.Generator().manual_seed(seed))


def _mask7(batch: int = B) -> torch.Tensor:
    mask = torch.ones(batch, 35, dtype=torch.bool)
    mask[:, [6, 13, 20, 27, 34]] = False  # 7th joint absent (6-DoF data)
    return mask


def _maxdiff(a: tuple, b: tuple) -> float:
    return max((p - q).abs().max().item() for p, q in zip(a, b, strict=True))


# ------------------------------------------------------------------------------------------------------------ config
def test_config_roundtrip_and_yaml() -> None:
    cfg = FDNConfig(n_joints=7, dropout=0.1, mask_u=True)
    assert FDNConfig.from_dict(cfg.to_dict()) == cfg
    assert FDNConfig.from_yaml("estimator/fdn.yaml") == FDNConfig()
    assert FDNConfig.from_dict({"model": {"n_filters": 4}}).n_filters == 4
    assert FDNConfig().n_patches == 5 and FDNConfig().n_inputs == 30 and FDNConfig(n_joints=7).n_inputs == 35
    assert FDNConfig().channel_slice("u") == slice(18, 24)


@pytest.mark.parametrize(
    ("data", "error", "text"),
    [
        ({"d_modle": 64}, KeyError, "d_modle"),
        ({"n_heads": "8"}, TypeError, "n_heads"),
        ({"use_fef": 1}, TypeError, "use_fef"),
        ({"d_model": 100, "n_heads": 8}, ValueError, "divisible"),
        ({"cutoff_hz": 20.0}, ValueError, "cutoff_hz"),
        ({"trend_head": False, "residual_head": False}, ValueError, "both"),
        ({"init": "xavier"}, ValueError, "init"),
    ],
)
def test_config_rejects_bad_values(data: dict, error: type, text: str) -> None:
    with pytest.raises(error, match=text):
        FDNConfig.from_dict(data, source="bad.yaml")


def test_config_error_names_source() -> None:
    with pytest.raises(KeyError, match="bad.yaml"):
        FDNConfig.from_dict({"nope": 1}, source="bad.yaml")


# ------------------------------------------------------------------------------------------------ shapes and counts
def test_forward_shapes_and_output_type(x6: torch.Tensor) -> None:
    model = FDN(seed=0).eval()
    out = model(x6)
    assert isinstance(out, FDNOutput)
    for t in out:
        assert t.shape == (B, 100, 6) and t.dtype == torch.float32 and torch.isfinite(t).all()
    assert out.logvar.min() >= -10.0 and out.logvar.max() <= 2.0


def test_parameter_counts_match_authors() -> None:
    assert count_parameters(FDN(FDNConfig(init="pytorch"))) == 1_950_178
    assert count_parameters(FDN(FDNConfig(n_joints=7, init="pytorch"))) == 1_969_658
    text = describe(FDNConfig())
    assert "1,950,178" in text and "encoders.u" in text and "406,016" in text


def test_input_validation(x6: torch.Tensor) -> None:
    model = FDN(seed=0)
    with pytest.raises(ValueError, match=r"\(B, 100, 30\)"):
        model(x6[:, :50])
    with pytest.raises(TypeError, match="bool"):
        model(x6, torch.ones(B, 30))
    with pytest.raises(ValueError, match="channel_mask"):
        model(x6, torch.ones(B, 29, dtype=torch.bool))


# ------------------------------------------------------------------------------------------------------- ablations
def _pair(name: str) -> tuple[FDN, FDN]:
    """Full model and the ablation with the same seed (identical weights where modules coincide)."""
    full = FDN(FDNConfig(init="pytorch"), seed=5).eval()
    abl = FDN(FDNConfig.ablation(name, init="pytorch"), seed=5).eval()
    return full, abl


@pytest.mark.parametrize("name", sorted(ABLATIONS))
def test_each_ablation_builds_and_runs(name: str, x6: torch.Tensor) -> None:
    model = FDN(FDNConfig.ablation(name), seed=0)
    out = model.train()(x6, sample=False)
    assert out.trend.shape == (B, 100, 6) and torch.isfinite(out.trend).all()
    out.trend.sum().backward() if model.config.trend_head else out.mu.sum().backward()


def test_ablation_parameter_deltas() -> None:
    full = count_parameters(FDN(FDNConfig(init="pytorch")))
    n = {k: count_parameters(FDN(FDNConfig.ablation(k, init="pytorch"))) for k in ABLATIONS}
    assert full - n["wo_fef"] == 116_000
    assert full - n["wo_fef_w"] == 76_832  # gate only
    assert full - n["wo_fef_moe"] == 76_832 + 51 * 24 * 31
    assert full - n["wo_modspec"] == 3 * 406_016
    assert full - n["wo_trdhead"] == 64_100 and full - n["wo_reshead"] == 2 * 64_100
    assert n["wo_fpf"] == full


def test_wo_reshead_zeroes_residual(x6: torch.Tensor) -> None:
    model = FDN(FDNConfig.ablation("wo_reshead"), seed=0).eval()
    out = model(x6, sample=True)
    assert torch.count_nonzero(out.mu) == 0 and torch.count_nonzero(out.logvar) == 0
    assert torch.count_nonzero(out.sample) == 0 and out.trend.abs().sum() > 0


def test_wo_trdhead_zeroes_trend(x6: torch.Tensor) -> None:
    model = FDN(FDNConfig.ablation("wo_trdhead"), seed=0).eval()
    out = model(x6, sample=False)
    assert torch.count_nonzero(out.trend) == 0 and out.mu.abs().sum() > 0


def test_fpf_wiring_matches_unfiltered_model(x6: torch.Tensor) -> None:
    full, nofpf = _pair("wo_fpf")
    nofpf.load_state_dict(full.state_dict())
    a, raw = full(x6, sample=False), nofpf(x6, sample=False)
    assert (a.trend - raw.trend).abs().max() > 1e-3  # filtering changes the output
    assert torch.allclose(a.trend, full.fpf_trend(raw.trend), atol=1e-6)
    assert torch.allclose(a.mu, full.fpf_residual(raw.mu), atol=1e-6)
    assert torch.equal(a.logvar, raw.logvar)  # log-variance is not filtered (authors)


def test_single_head_ablations_use_15hz_lowpass() -> None:
    wo_res = FDN(FDNConfig.ablation("wo_reshead"))
    wo_trd = FDN(FDNConfig.ablation("wo_trdhead"))
    assert wo_res.fpf_trend.kind == "low" and wo_res.fpf_trend.cutoff_hz == 15.0 and wo_res.fpf_residual is None
    assert wo_trd.fpf_residual.kind == "low" and wo_trd.fpf_residual.cutoff_hz == 15.0 and wo_trd.fpf_trend is None


def test_fef_variants_structure(x6: torch.Tensor) -> None:
    assert FDN(FDNConfig.ablation("wo_fef")).fef is None
    w = FDN(FDNConfig.ablation("wo_fef_w")).fef
    assert w.gate is None and w.kernel_weight.shape == (51, 24, 32)
    alpha = w.expert_weights(x6[..., :24])
    assert torch.allclose(alpha, torch.full_like(alpha, 1 / 32))
    moe = FDN(FDNConfig.ablation("wo_fef_moe")).fef
    assert moe.gate is None and moe.kernel_weight.shape == (51, 24, 1)
    gated = FDN(seed=0).fef
    a = gated.expert_weights(x6[..., :24])
    assert torch.allclose(a.sum(-1), torch.ones(B)) and a.shape == (B, 32)


def test_fef_at_authors_init_is_near_identity(x6: torch.Tensor) -> None:
    fef = FDN(seed=0).fef
    xn, _, _ = revin_normalize(x6[..., :24])
    rel = ((fef(xn) - xn).norm() / xn.norm()).item()
    assert rel < 0.02
    gains = torch.nn.functional.softplus(fef.kernel_weight)
    assert abs(gains.mean().item() - 1.0) < 1e-3 and 0.003 < gains.std().item() < 0.01


def test_modspec_shared_encoder(x6: torch.Tensor) -> None:
    model = FDN(FDNConfig.ablation("wo_modspec"), seed=0)
    assert list(model.encoders) == ["shared"]
    assert model(x6, sample=False).trend.shape == (B, 100, 6)


# --------------------------------------------------------------------------------------------------------- filters
def _band_energy(y: torch.Tensor, lo_hz: float, hi_hz: float, fs: float = 100.0) -> float:
    """Fraction of (Hann-windowed) spectral energy of (B, T, C) between lo and hi Hz."""
    t = y.shape[1]
    win = torch.hann_window(t, periodic=False, dtype=torch.float64)[None, :, None]
    spec = torch.fft.rfft(y.double() * win, dim=1).abs().square().sum(dim=(0, 2))
    f = torch.fft.rfftfreq(t, 1.0 / fs)
    band = (f >= lo_hz) & (f <= hi_hz)
    return (spec[band].sum() / spec.sum()).item()


def test_fpf_output_has_no_energy_outside_band() -> None:
    g = torch.Generator().manual_seed(0)
    white = torch.randn(64, 100, 6, generator=g)
    low = FrequencyPassFilter(100, 100.0, "low", 1.0)
    band = FrequencyPassFilter(100, 100.0, "band", 1.0, 15.0)
    assert _band_energy(white, 5.0, 50.0) > 0.8
    assert _band_energy(low(white), 5.0, 50.0) < 1e-4
    assert _band_energy(band(white), 25.0, 50.0) < 1e-3
    # a 10 Hz tone passes the band-pass and is removed by the 1 Hz low-pass (up to the reflection-padding kink)
    t = torch.arange(100, dtype=torch.float32) / 100.0
    tone = torch.sin(2 * math.pi * 10.0 * t)[None, :, None]
    assert low(tone).abs().max() < 0.1
    assert (band(tone) - tone)[:, 25:75].abs().max() < 0.05
    assert band(torch.sin(2 * math.pi * 30.0 * t)[None, :, None])[:, 25:75].abs().max() < 0.03


def test_fpf_matrix_equals_fft_path() -> None:
    x = torch.randn(4, 100, 6)
    for filt in (FrequencyPassFilter(100, 100.0, "low", 1.0), FrequencyPassFilter(100, 100.0, "band", 1.0, 15.0)):
        assert torch.allclose(filt(x), filt(x, use_matrix=True), atol=1e-5)


def test_model_forecasts_are_band_limited(x6: torch.Tensor) -> None:
    out = FDN(FDNConfig(init="pytorch"), seed=2).eval()(x6, sample=False)
    assert _band_energy(out.trend, 5.0, 50.0) < 1e-4
    assert _band_energy(out.mu, 25.0, 50.0) < 1e-3


def test_filtered_residual_variance_matches_sample_variance(x6: torch.Tensor) -> None:
    model = FDN(FDNConfig(init="pytorch", filter_residual_variance=True), seed=3).eval()
    g = torch.Generator().manual_seed(0)
    x = x6[:1].expand(400, -1, -1)
    out = model(x, sample=True, generator=g)
    emp_var = (out.sample - out.mu).var(dim=0)
    pred_var = out.logvar[0].exp()
    ratio = (emp_var / pred_var).mean().item()
    assert abs(ratio - 1.0) < 0.05
    plain = FDN(FDNConfig(init="pytorch"), seed=3).eval()(x6, sample=False)
    assert not torch.allclose(plain.logvar, model(x6, sample=False).logvar)


# ------------------------------------------------------------------------------------------------------- sampling
def test_sampling_switches(x6: torch.Tensor) -> None:
    model = FDN(seed=0).eval()
    assert model(x6).sample is not None  # authors: sample at inference
    assert model(x6, sample=False).sample is None
    quiet = FDN(FDNConfig(sample_at_inference=False), seed=0).eval()
    assert quiet(x6).sample is None and quiet.train()(x6).sample is not None
    g1, g2 = torch.Generator().manual_seed(4), torch.Generator().manual_seed(4)
    assert torch.equal(model(x6, generator=g1).sample, model(x6, generator=g2).sample)


# -------------------------------------------------------------------------------------------------------- masking
def test_revin_masked_channels_have_unit_stats() -> None:
    x = torch.randn(2, 100, 4) * 5 + 3
    mask = torch.tensor([[True, False, True, True], [True, True, True, False]])
    xn, mean, std = revin_normalize(x, mask)
    assert mean[0, 0, 1] == 0 and std[0, 0, 1] == 1 and mean[1, 0, 3] == 0 and std[1, 0, 3] == 1
    assert torch.allclose(xn[0, :, 1], x[0, :, 1])
    assert torch.allclose(xn[0, :, 0].std(), torch.tensor(1.0), atol=1e-5)


@pytest.mark.parametrize("implementation", ["reference", "fused"])
def test_masked_inputs_do_not_matter_n7(implementation: str) -> None:
    model = FDN(FDNConfig(n_joints=7, init="pytorch"), seed=1, implementation=implementation).eval()
    x, mask = _x7(), _mask7()
    x2 = x.clone()
    x2[..., ~mask[0]] = torch.randn(B, 100, 5) * 100
    a, b = model(x, mask, sample=False), model(x2, mask, sample=False)
    assert _maxdiff(a[:3], b[:3]) < 1e-5
    # masking the 7th joint equals feeding zeros there
    x3 = x.clone()
    x3[..., ~mask[0]] = 0.0
    assert _maxdiff(a[:3], model(x3, mask, sample=False)[:3]) < 1e-5
    unmasked = model(x2, None, sample=False)
    assert _maxdiff(a[:3], unmasked[:3]) > 1e-3


def test_mask_u_freezes_skips_and_ignores_u(x6: torch.Tensor) -> None:
    model = FDN(FDNConfig(mask_u=True, init="pytorch"), seed=0).eval()
    assert not any(p.requires_grad for p in model.encoders["u"].parameters())
    assert count_parameters(model, trainable_only=True) == 1_950_178 - 406_016
    x2 = x6.clone()
    x2[..., 18:24] = torch.randn(B, 100, 6) * 50
    assert _maxdiff(model(x6, sample=False)[:3], model(x2, sample=False)[:3]) < 1e-5
    # the u encoder is not run: changing its weights changes nothing
    with torch.no_grad():
        for p in model.encoders["u"].parameters():
            p.add_(1.0)
    assert _maxdiff(model(x6, sample=False)[:3], model(x2, sample=False)[:3]) < 1e-5


# -------------------------------------------------------------------------------------------------------- gradients
@pytest.mark.parametrize("implementation", ["reference", "fused"])
def test_gradient_reaches_every_trainable_parameter(implementation: str, x6: torch.Tensor) -> None:
    from estimator.losses import FDNLoss

    # authors' init: with PyTorch's default the M FEF kernels are identical (ones), so the gate has no gradient
    model = FDN(FDNConfig(), seed=0, implementation=implementation).train()
    out = model(x6, sample=False)
    y = torch.randn(B, 100, 6)
    FDNLoss(model.config)(out, 0.5 * y, 0.5 * y).total.backward()
    missing = [n for n, p in model.named_parameters() if p.requires_grad and (p.grad is None or not p.grad.any())]
    assert not missing


def test_fused_gradients_equal_reference(x6: torch.Tensor) -> None:
    from estimator.losses import FDNLoss

    cfg = FDNConfig(init="pytorch", dropout=0.0)
    grads = {}
    for impl in ("reference", "fused"):
        model = FDN(cfg, seed=0, implementation=impl).train()
        out = model(x6, sample=False)
        y = torch.linspace(-1, 1, B * 100 * 6).reshape(B, 100, 6)
        FDNLoss(cfg)(out, y, 0.3 * y).total.backward()
        grads[impl] = {n: p.grad.clone() for n, p in model.named_parameters()}
    for name, g_ref in grads["reference"].items():
        g = grads["fused"][name]
        assert torch.allclose(g, g_ref, atol=1e-6 + 1e-4 * g_ref.abs().max().item()), name


# -------------------------------------------------------------------------------------------------------- fast path
@pytest.mark.parametrize("name", ["full", "wo_fef", "wo_fef_w", "wo_modspec", "wo_trdhead", "wo_reshead"])
def test_fast_path_equals_eager(name: str, x6: torch.Tensor) -> None:
    model = FDN(FDNConfig.ablation(name, init="pytorch"), seed=7, implementation="reference").eval()
    ref = model(x6, sample=False)
    fast = model.fast_forecaster()(x6)
    assert _maxdiff(ref[:3], fast) < 1e-5
    model.implementation = "fused"
    assert _maxdiff(ref[:3], model(x6, sample=False)[:3]) < 1e-5


@pytest.mark.parametrize("overrides", [{"mask_u": True}, {"circular_patch_embedding": False},
                                       {"filter_residual_variance": True}, {"use_revin": False}, {}])
def test_fast_path_equals_eager_options(overrides: dict, x6: torch.Tensor) -> None:
    model = FDN(FDNConfig(init="pytorch", **overrides), seed=8, implementation="reference").eval()
    assert _maxdiff(model(x6, sample=False)[:3], model.fast_forecaster()(x6)) < 1e-5


def test_fast_path_equals_eager_n7_masked_batch1() -> None:
    model = FDN(FDNConfig(n_joints=7, init="pytorch"), seed=9, implementation="reference").eval()
    fast = model.fast_forecaster()
    for batch in (1, 5):
        x, mask = _x7(batch, seed=batch), _mask7(batch)
        assert _maxdiff(model(x, mask, sample=False)[:3], fast(x, mask)) < 1e-5


def test_fused_eval_cache_follows_weight_changes(x6: torch.Tensor) -> None:
    model = FDN(FDNConfig(init="pytorch"), seed=0).eval()
    with torch.no_grad():
        first = model(x6, sample=False)
        assert torch.equal(first.trend, model(x6, sample=False).trend)  # cached weights reused
        model.heads.linears["trend"].bias.add_(1.0)
        second = model(x6, sample=False)
    model.implementation = "reference"
    assert (second.trend - first.trend).abs().min() > 0.5
    assert _maxdiff(second[:3], model(x6, sample=False)[:3]) < 1e-5


def test_fast_forecaster_is_a_snapshot(x6: torch.Tensor) -> None:
    model = FDN(seed=0).eval()
    fast = model.fast_forecaster()
    before = fast(x6)
    with torch.no_grad():
        model.heads.linears["trend"].bias.add_(1.0)
    assert _maxdiff(before, fast(x6)) == 0.0
    with pytest.raises(RuntimeError):
        fast.train()


# ------------------------------------------------------------------------------------------------ init, determinism
def test_authors_initialisation() -> None:
    model = FDN(seed=0)
    assert torch.all(model.encoders["dq"].layers[0].norm1.weight == 1)
    assert torch.all(model.encoders["dq"].layers[0].ffn_in.bias == 0)
    w = model.encoders["qdot"].layers[1].attention.q_proj.weight
    assert abs(w.std().item() - 0.01) < 1e-3
    conv = model.encoders["u"].token_embedding.conv.weight
    assert abs(conv.std().item() - 0.01) < 1e-3
    default = FDN(FDNConfig(init="pytorch"), seed=0)
    assert default.encoders["qdot"].layers[1].attention.q_proj.weight.std() > 0.03


def test_seed_determinism(x6: torch.Tensor) -> None:
    state = torch.random.get_rng_state()
    a, b, c = FDN(seed=11), FDN(seed=11), FDN(seed=12)
    assert torch.equal(torch.random.get_rng_state(), state)  # global RNG untouched
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    outs = []
    for _ in range(2):
        torch.manual_seed(3)
        outs.append(a.train()(x6, sample=False).trend)
    assert torch.equal(outs[0], outs[1])  # dropout is reproducible under torch.manual_seed


def test_state_dict_has_parameters_only() -> None:
    model = FDN(seed=0)
    keys = set(model.state_dict())
    assert keys == {n for n, _ in model.named_parameters()}
    assert all(np.all(np.isfinite(v.numpy())) for v in model.state_dict().values())


# --------------------------------------------------------------------------------------------------------- dropout
def test_fast_dropout_statistics_and_gradient() -> None:
    from estimator.models.layers.dropout import dropout_mask, fast_dropout

    torch.manual_seed(0)
    for p in (0.1, 0.2, 0.5):
        m = dropout_mask((1000, 1000), p)
        assert abs((m == 0).float().mean().item() - p) < 3e-3
        values = m.unique().tolist()
        assert len(values) == 2 and values[0] == 0.0 and values[1] == pytest.approx(1 / (1 - p))
    x = torch.ones(50, 40, requires_grad=True)
    y = fast_dropout(x, 0.2, True)
    y.sum().backward()
    assert torch.equal(x.grad, y.detach())
    assert fast_dropout(x, 0.2, False) is x
    torch.manual_seed(1)
    a = dropout_mask((64,), 0.3)
    torch.manual_seed(1)
    assert torch.equal(a, dropout_mask((64,), 0.3))


@pytest.mark.slow
def test_compiled_fast_path_equals_eager(x6: torch.Tensor) -> None:
    model = FDN(FDNConfig(init="pytorch"), seed=3, implementation="reference").eval()
    fast = model.fast_forecaster(compile=True)
    assert _maxdiff(model(x6, sample=False)[:3], fast(x6)) < 1e-5
