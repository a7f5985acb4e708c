"""ONNX export of an FDN's inference path, and an ONNX Runtime forecaster with an eager fallback.

``export_onnx(model, path)`` writes the fused, sampling-free forward ``(x, channel_mask) -> (trend, mu, logvar)``
(x (B, L, 5n) float32, channel_mask (B, 5n) bool; outputs (B, T, 6) float32) with a dynamic batch axis unless
``batch_size`` is given. ``load_onnx(path, model=None)`` returns an :class:`OnnxForecaster`; when ``onnx`` /
``onnxruntime`` are not installed (the ``export`` extra) or the file cannot be loaded, it falls back to the eager
:class:`~estimator.models.fast.FastFDN` of ``model`` (and says so in ``backend``).
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from estimator.models.fast import FastFDN
from estimator.models.fdn import FDN
from estimator.models.fused import fused_forward, fused_weights

__all__ = ["export_onnx", "load_onnx", "OnnxForecaster", "onnx_available", "INPUT_NAMES", "OUTPUT_NAMES"]

INPUT_NAMES = ("x", "channel_mask")
OUTPUT_NAMES = ("trend", "mu", "logvar")


def onnx_available() -> bool:
    """True when both ``onnx`` and ``onnxruntime`` can be imported."""
    return importlib.util.find_spec("onnx") is not None and importlib.util.find_spec("onnxruntime") is not None


class _ExportWrapper(nn.Module):
    """Graph-friendly inference forward with weights as constants: (x, channel_mask) -> (trend, mu, logvar)."""

    def __init__(self, model: FDN, attention: str = "dense"):
        super().__init__()
        self.attention = attention
        self.model = model
        cfg = model.config
        with torch.no_grad():
            self.weights = fused_weights(model).detached()
        self.u_slice = cfg.channel_slice("u")

    def forward(self, x: Tensor, channel_mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        cfg = self.model.config
        mask = channel_mask
        if cfg.mask_u:
            keep_u = torch.ones(cfg.n_inputs, dtype=torch.bool)
            keep_u[self.u_slice] = False
            mask = mask & keep_u
        trend, mu, logvar = fused_forward(cfg, self.weights, x, mask, training=False, attention=self.attention)
        filt = self.model.fpf_residual
        if cfg.filter_residual_variance and cfg.residual_head and filt is not None:
            logvar = filt.filter_variance(logvar.exp()).log()
        return trend, mu, logvar


def export_onnx(model: FDN, path: str | Path, batch_size: int | None = None, opset: int = 18,
                dynamo: bool = True, attention: str = "dense") -> Path:
    """Export ``model``'s inference path to ``path`` (.onnx); dynamic batch unless ``batch_size`` is given.

    ``attention``: 'dense' (block-diagonal dense attention, fastest at small batch) or 'sdpa' (per sequence,
    memory linear in the batch; better for very large batches).

    Tries the dynamo exporter first (``dynamo=True``) and falls back to the legacy TorchScript exporter.
    Raises ``RuntimeError`` naming the path if both fail, ``ImportError`` if ``onnx`` is missing.
    """
    if importlib.util.find_spec("onnx") is None:
        raise ImportError("export_onnx needs the 'onnx' package (the 'export' extra: pip install 'fdn-env[export]')")
    cfg = model.config
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if attention not in ("dense", "sdpa"):
        raise ValueError(f"export_onnx: attention must be 'dense' or 'sdpa', got {attention!r}")
    wrapper = _ExportWrapper(model, attention).eval()
    b = batch_size or 2
    example = (torch.zeros(b, cfg.seq_len, cfg.n_inputs), torch.ones(b, cfg.n_inputs, dtype=torch.bool))
    errors: list[str] = []
    if dynamo:
        try:
            kwargs = {}
            if batch_size is None:
                batch = torch.export.Dim("batch", min=1, max=65536)
                kwargs["dynamic_shapes"] = ({0: batch}, {0: batch})
            program = torch.onnx.export(wrapper, example, dynamo=True, input_names=list(INPUT_NAMES),
                                        output_names=list(OUTPUT_NAMES), opset_version=opset, **kwargs)
            program.save(str(path))
            return path
        except Exception as exc:  # noqa: BLE001 - fall back to the legacy exporter, report both if it fails too
            errors.append(f"dynamo exporter: {type(exc).__name__}: {exc}")
    try:
        dynamic_axes = None if batch_size is not None else {n: {0: "batch"} for n in (*INPUT_NAMES, *OUTPUT_NAMES)}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(wrapper, example, str(path), dynamo=False, input_names=list(INPUT_NAMES),
                              output_names=list(OUTPUT_NAMES), opset_version=opset, dynamic_axes=dynamic_axes)
        return path
    except Exception as exc:  # noqa: BLE001
        errors.append(f"legacy exporter: {type(exc).__name__}: {exc}")
    raise RuntimeError(f"export_onnx({path}): both exporters failed:\n" + "\n".join(errors))


class OnnxForecaster:
    """Run an exported FDN with ONNX Runtime, or eagerly with :class:`FastFDN` as a fallback.

    ``forecaster(x, channel_mask=None) -> (trend, mu, logvar)`` torch tensors (B, T, 6). ``backend`` is
    'onnxruntime' or 'eager'. ``intra_op_threads`` sets ONNX Runtime's thread count (None = its default).
    """

    def __init__(self, path: str | Path | None = None, model: FDN | None = None,
                 intra_op_threads: int | None = 1):
        self.path = None if path is None else Path(path)
        self.session = None
        self.eager: FastFDN | None = None
        self.config = None if model is None else model.config
        reason = ""
        if self.path is not None and onnx_available():
            try:
                import onnxruntime as ort

                opts = ort.SessionOptions()
                if intra_op_threads is not None:
                    opts.intra_op_num_threads = int(intra_op_threads)
                    opts.inter_op_num_threads = 1
                opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
                self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
            except Exception as exc:  # noqa: BLE001 - fall back to eager below
                reason = f"{type(exc).__name__}: {exc}"
        elif self.path is not None:
            reason = "onnx/onnxruntime not installed"
        if self.session is None:
            if model is None:
                raise RuntimeError(f"OnnxForecaster: cannot run {self.path} ({reason or 'no path'}) and no eager "
                                   "model was given for the fallback")
            self.eager = model.fast_forecaster()
            if reason:
                warnings.warn(f"OnnxForecaster: using the eager fallback ({reason})", RuntimeWarning, stacklevel=2)
        self._n_inputs = None if self.session is None else self.session.get_inputs()[0].shape[2]

    @property
    def backend(self) -> str:
        return "onnxruntime" if self.session is not None else "eager"

    def __call__(self, x: Tensor | np.ndarray, channel_mask: Tensor | np.ndarray | None = None
                 ) -> tuple[Tensor, Tensor, Tensor]:
        """(B, L, 5n) histories -> (trend, mu, logvar), each (B, T, 6) float32 tensors."""
        if self.session is None:
            assert self.eager is not None
            xt = torch.as_tensor(x, dtype=torch.float32)
            mt = None if channel_mask is None else torch.as_tensor(channel_mask, dtype=torch.bool)
            return self.eager(xt, mt)
        xn = np.ascontiguousarray(x.detach().cpu().numpy() if isinstance(x, Tensor) else x, dtype=np.float32)
        if xn.ndim != 3 or xn.shape[2] != self._n_inputs:
            raise ValueError(f"OnnxForecaster({self.path}): expected x of shape (B, L, {self._n_inputs}), "
                             f"got {xn.shape}")
        if channel_mask is None:
            mn = np.ones((xn.shape[0], xn.shape[2]), dtype=bool)
        else:
            mn = channel_mask.detach().cpu().numpy() if isinstance(channel_mask, Tensor) else channel_mask
            mn = np.ascontiguousarray(np.broadcast_to(np.asarray(mn, dtype=bool), (xn.shape[0], xn.shape[2])))
        outs = self.session.run(list(OUTPUT_NAMES), {"x": xn, "channel_mask": mn})
        return tuple(torch.from_numpy(o) for o in outs)  # type: ignore[return-value]


def load_onnx(path: str | Path, model: FDN | None = None, intra_op_threads: int | None = 1) -> OnnxForecaster:
    """Open an exported model (see :class:`OnnxForecaster`); ``model`` enables the eager fallback."""
    return OnnxForecaster(path, model=model, intra_op_threads=intra_op_threads)
