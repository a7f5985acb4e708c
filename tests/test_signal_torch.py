"""Tests for estimator.signal_torch: agreement with the numpy filters, batching, gradients, caching."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from estimator import signal as sig_np
from estimator import signal_torch as sig_t

torch.set_num_threads(1)
FS = 100.0


@pytest.fixture()
def batch() -> np.ndarray:
    return np.random.default_rng(0).normal(size=(4, 100, 6)) * 50.0


@pytest.mark.parametrize("method", ["fft", "matrix"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_torch_matches_numpy(batch: np.ndarray, method: str, dtype: torch.dtype) -> None:
    x = torch.tensor(batch, dtype=dtype)
    xn = x.double().numpy()  # the numpy reference on the same (rounded) input
    # float32 arithmetic: compare relative to the signal scale (50), i.e. 1e-6 relative
    atol = 1e-9 if dtype == torch.float64 else 1e-6 * 50.0
    np.testing.assert_allclose(
        sig_t.lowpass(x, 1.0, FS, method=method).double().numpy(), sig_np.lowpass(xn, 1.0, FS, axis=1), atol=atol
    )
    np.testing.assert_allclose(
        sig_t.bandpass(x, 1.0, 15.0, FS, method=method).double().numpy(),
        sig_np.bandpass(xn, 1.0, 15.0, FS, axis=1),
        atol=atol,
    )
    trend, res = sig_t.decompose(x, 1.0, FS, method=method)
    trend_np, res_np = sig_np.decompose(xn, 1.0, FS, axis=1)
    np.testing.assert_allclose(trend.double().numpy(), trend_np, atol=atol)
    np.testing.assert_allclose(res.double().numpy(), res_np, atol=atol)
    assert trend.dtype == dtype and trend.shape == x.shape


def test_float64_agreement_is_1e_minus_6_strict(batch: np.ndarray) -> None:
    x = torch.tensor(batch)
    diff = (sig_t.lowpass(x, 1.0, FS) - torch.tensor(sig_np.lowpass(batch, 1.0, FS, axis=1))).abs().max()
    assert float(diff) < 1e-6


@pytest.mark.parametrize("n", [1, 2, 7, 100, 333])
def test_lengths_and_unbatched_input(n: int) -> None:
    x = np.random.default_rng(n).normal(size=(n, 3))
    out = sig_t.bandpass(torch.tensor(x), 1.0, 15.0, FS)
    assert out.shape == (n, 3)
    np.testing.assert_allclose(out.numpy(), sig_np.bandpass(x, 1.0, 15.0, FS), atol=1e-10)


def test_gradients_flow_through_the_filters() -> None:
    x = torch.randn(2, 100, 6, dtype=torch.float64, requires_grad=True)
    trend, res = sig_t.decompose(x)
    loss = (trend**2).sum() + (sig_t.bandpass(res, 1.0, 15.0, FS) ** 2).sum()
    loss.backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and float(x.grad.abs().sum()) > 0
    small = torch.randn(1, 12, 2, dtype=torch.float64, requires_grad=True)
    for method in ("fft", "matrix"):
        assert torch.autograd.gradcheck(lambda v, m=method: sig_t.lowpass(v, 5.0, FS, method=m), (small,))


def test_module_and_cache() -> None:
    module = sig_t.FrequencyPassFilter("band", 1.0, FS, high_hz=15.0)
    x = torch.randn(3, 100, 6)
    torch.testing.assert_close(module(x), sig_t.bandpass(x, 1.0, 15.0, FS))
    assert "band" in repr(module) and not list(module.parameters())
    a, pad = sig_t.fpf_response_tensor(100, FS, "low", 1.0)
    b, _ = sig_t.fpf_response_tensor(100, FS, "low", 1.0)
    assert a is b and pad == 50  # cached per (T, fs, cutoff, ...)
    np.testing.assert_allclose(a.double().numpy(), sig_np.fpf_response(100, FS, "low", 1.0)[0], rtol=1e-7)
    with pytest.raises(ValueError):
        sig_t.FrequencyPassFilter("band", 1.0, FS, high_hz=0.5)
    with pytest.raises(ValueError, match="shape"):
        sig_t.lowpass(torch.randn(2, 3, 4, 5), 1.0, FS)
    with pytest.raises(TypeError):
        sig_t.lowpass(torch.arange(10), 1.0, FS)


def test_matrix_form_is_the_numpy_filter() -> None:
    x = np.random.default_rng(1).normal(size=(100, 4))
    matrix = sig_t.fpf_matrix(100, FS, "low", 1.0)
    np.testing.assert_allclose(matrix @ x, sig_np.lowpass(x, 1.0, FS), atol=1e-12)
