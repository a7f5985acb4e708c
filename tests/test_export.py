"""ONNX export of the FDN inference path: equal outputs to the eager model (1e-5), dynamic batch, eager fallback."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from estimator.export import OnnxForecaster, export_onnx, load_onnx, onnx_available
from estimator.models import FDN, FDNConfig

torch.set_num_threads(1)

needs_onnx = pytest.mark.skipif(not onnx_available(), reason="onnx/onnxruntime not installed (export extra)")


def _maxdiff(a: tuple, b: tuple) -> float:
    return max((p - q).abs().max().item() for p, q in zip(a, b, strict=True))


@pytest.fixture(scope="module")
def model() -> FDN:
    return FDN(FDNConfig(init="pytorch"), seed=0, implementation="reference").eval()


@pytest.fixture(scope="module")
def onnx_path(model: FDN, tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not onnx_available():
        pytest.skip("onnx/onnxruntime not installed (export extra)")
    return export_onnx(model, tmp_path_factory.mktemp("onnx") / "fdn.onnx")


@needs_onnx
@pytest.mark.parametrize("batch", [1, 4])
def test_onnx_equals_eager(model: FDN, onnx_path: Path, batch: int) -> None:
    forecaster = load_onnx(onnx_path, model)
    assert forecaster.backend == "onnxruntime"
    x = torch.randn(batch, 100, 30, generator=torch.Generator().manual_seed(batch)) * 2
    assert _maxdiff(model(x, sample=False)[:3], forecaster(x)) < 1e-5


@needs_onnx
def test_onnx_channel_mask(model: FDN, onnx_path: Path) -> None:
    forecaster = load_onnx(onnx_path, model)
    x = torch.randn(2, 100, 30)
    mask = torch.ones(2, 30, dtype=torch.bool)
    mask[1, 18:24] = False
    assert _maxdiff(model(x, mask, sample=False)[:3], forecaster(x, mask)) < 1e-5
    assert _maxdiff(forecaster(x, mask), forecaster(x)) > 1e-4
    with pytest.raises(ValueError, match="expected x"):
        forecaster(torch.zeros(1, 100, 29))


def test_eager_fallback(model: FDN, tmp_path: Path) -> None:
    x = torch.randn(2, 100, 30)
    eager = OnnxForecaster(None, model=model)
    assert eager.backend == "eager"
    assert _maxdiff(model(x, sample=False)[:3], eager(x)) < 1e-5
    with pytest.warns(RuntimeWarning, match="eager fallback"):
        broken = load_onnx(tmp_path / "missing.onnx", model)
    assert broken.backend == "eager"
    with pytest.raises(RuntimeError, match="no eager model"):
        load_onnx(tmp_path / "missing.onnx")
