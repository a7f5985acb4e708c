"""Baseline hyperparameters: one frozen dataclass per model, loaded from ``configs/estimator/<model>.yaml``.

Defaults are the authors' baseline settings (reference digest §2.3). Every config shares the sizes of the problem
(``n_joints``, L, T, outputs, sampling rate), the dropout and the initialisation scheme; ``probabilistic`` says
whether the model's predictive std is used when it is scored (GPR: switchable, the authors scored it by its mean).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from estimator.models.fdn_config import coerce_field

__all__ = [
    "BaselineConfig",
    "MINNConfig",
    "RBFConfig",
    "GPRConfig",
    "LSTMConfig",
    "CNNConfig",
    "LSTMEncDecConfig",
    "TransformerConfig",
    "PatchTSTConfig",
    "ITransformerConfig",
]


@dataclass(frozen=True)
class BaselineConfig:
    """Fields common to every baseline (shapes: B batch, L history, T horizon, n joints).

    Inputs are the pipeline's z-scored ``(B, L, 5n)`` = ``[dq, qdot, qddot, u, q0]``; baselines see
    ``x' = [q, qdot, qddot, u]`` (4n channels, q = dq + q0 re-normalised with training statistics of q).
    """

    #: "point" (x'_t -> W_t), "seq2point" (x'_{t-L+1..t} -> W_t) or "seq2seq" (-> W_{t+1..t+T})
    kind: ClassVar[str] = "seq2seq"

    n_joints: int = 6
    """n, joints per modality."""
    seq_len: int = 100
    """L, history length in samples (point models use only the last row)."""
    pred_len: int = 100
    """T, forecast horizon in samples (point estimates are held over it)."""
    n_outputs: int = 6
    """wrench channels (fx, fy, fz, mx, my, mz)."""
    fs_hz: float = 100.0
    """sampling rate in Hz."""
    dropout: float = 0.2
    """dropout probability (where the model has dropout)."""
    init: str = "authors"
    """'authors' = N(0, 0.01^2) weights, zero biases, unit norm weights (digest §1.9); 'pytorch' = module defaults."""
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    """free-form metadata carried through to_dict."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(f.default, int) and not isinstance(f.default, bool):
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise ValueError(f"{name}.{f.name}={value!r} must be a positive int")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"{name}.dropout={self.dropout} must be in [0, 1)")
        if self.init not in ("authors", "pytorch"):
            raise ValueError(f"{name}.init={self.init!r} must be 'authors' or 'pytorch'")
        if self.fs_hz <= 0:
            raise ValueError(f"{name}.fs_hz={self.fs_hz} must be > 0")
        d_model, n_heads = getattr(self, "d_model", None), getattr(self, "n_heads", None)
        if d_model and n_heads and d_model % n_heads:
            raise ValueError(f"{name}.d_model={d_model} is not divisible by n_heads={n_heads}")

    @property
    def n_inputs(self) -> int:
        """5n, channels of the pipeline input the model is fed."""
        return 5 * self.n_joints

    @property
    def n_features(self) -> int:
        """4n, channels of x' = [q, qdot, qddot, u]."""
        return 4 * self.n_joints

    @property
    def probabilistic(self) -> bool:
        """Whether the forecast's std is non-zero when scored."""
        return False

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["extra"] = dict(self.extra)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str | None = None) -> BaselineConfig:
        """Strict build from a mapping (a top-level ``model`` section is accepted); ``source`` names the file."""
        source = source or cls.__name__
        if not isinstance(data, dict):
            raise TypeError(f"{source}: expected a mapping, got {type(data).__name__}")
        if "model" in data and isinstance(data["model"], dict):
            data = data["model"]
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise KeyError(f"{source}: unknown {cls.__name__} key(s) {unknown}; valid keys: {sorted(known)}")
        defaults = cls()
        kwargs = {k: coerce_field(source, cls.__name__, k, v, getattr(defaults, k)) for k, v in data.items()}
        return cls(**kwargs)

    @classmethod
    def from_yaml(cls, path_or_relative: str | Path) -> BaselineConfig:
        """Load from a YAML path or a shipped config name (``configs.load_yaml`` resolves it)."""
        from configs import load_yaml

        return cls.from_dict(load_yaml(path_or_relative), source=str(path_or_relative))

    def replace(self, **changes: Any) -> BaselineConfig:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class MINNConfig(BaselineConfig):
    """MINN (improved, digest §2.3): x'_t -> MLP with ``e_layers`` hidden layers of ``d_model`` -> W_t."""

    kind: ClassVar[str] = "point"
    d_model: int = 128
    """hidden width."""
    e_layers: int = 1
    """hidden layers."""
    activation: str = "gelu"
    """'gelu' or 'relu'."""


@dataclass(frozen=True)
class RBFConfig(BaselineConfig):
    """RBF network: ``n_kernels`` normalised Gaussian kernels of x'_t, then a linear map (no bias) -> W_t."""

    kind: ClassVar[str] = "point"
    n_kernels: int = 28
    """number of kernels (the authors' script: 28)."""


@dataclass(frozen=True)
class GPRConfig(BaselineConfig):
    """Sparse variational GP (gpytorch SVGP): 6 independent tasks, ``num_inducing`` learned inducing points,
    constant mean, scaled ARD-RBF kernel, multitask Gaussian likelihood. x'_t -> N(W_t, var)."""

    kind: ClassVar[str] = "point"
    num_inducing: int = 1024
    """M, inducing points per task (initialised from the first M shuffled training samples)."""
    score_probabilistic: bool = True
    """True: scored with its predictive variance (fix of digest §7 item 2); False: by its mean only (authors)."""
    lengthscale_init: float = 0.0
    """initial ARD lengthscale (z-scored input units); 0 = gpytorch's default softplus(0) = 0.69 (authors). In 4n = 24
    dimensions that default makes every kernel value ~exp(-50), so short (CPU budget) runs set ~sqrt(4n)."""
    init: str = "pytorch"
    """GPR keeps gpytorch's initialisation (the authors skip initialize_params for it)."""

    @property
    def probabilistic(self) -> bool:
        return self.score_probabilistic


@dataclass(frozen=True)
class LSTMConfig(BaselineConfig):
    """LSTM seq-to-point: LayerNorm-LSTM cells over the history, linear head on the last hidden state -> W_t."""

    kind: ClassVar[str] = "seq2point"
    d_model: int = 128
    """hidden width."""
    e_layers: int = 1
    """stacked LSTM layers."""


@dataclass(frozen=True)
class CNNConfig(BaselineConfig):
    """CNN seq-to-point: Conv2d over the channel axis (+BN+ReLU), AvgPool(2,1), mean over time, linear -> W_t."""

    kind: ClassVar[str] = "seq2point"
    conv_channels: tuple[int, ...] = (128, 64, 32)
    """output channels of the conv blocks."""
    conv_kernels: tuple[int, ...] = (7, 7, 9)
    """kernel length along the input-channel axis (same padding)."""


@dataclass(frozen=True)
class LSTMEncDecConfig(BaselineConfig):
    """LSTM encoder-decoder: LN-LSTM encoder over x', LN-LSTM decoder fed back its own output from a zero token."""

    d_model: int = 128
    """hidden width."""
    e_layers: int = 1
    """stacked LSTM layers in encoder and decoder."""


@dataclass(frozen=True)
class TransformerConfig(BaselineConfig):
    """Transformer encoder-decoder with generative (one-shot, Informer-style) inference."""

    d_model: int = 128
    n_heads: int = 8
    e_layers: int = 2
    """encoder layers."""
    d_layers: int = 1
    """decoder layers."""
    d_ff: int = 512
    label_len: int = 50
    """decoder start tokens: the last ``label_len`` input rows, followed by T zero rows."""
    activation: str = "gelu"


@dataclass(frozen=True)
class PatchTSTConfig(BaselineConfig):
    """PatchTST with one shared channel-independent encoder over x', modified RevIN (latent de-normalisation),
    channel-mixing projection 4n -> 6 and a flatten-linear head; ``gaussian`` adds the PatchTST-Gaussian heads."""

    d_model: int = 128
    n_heads: int = 8
    e_layers: int = 2
    d_ff: int = 512
    patch_len: int = 24
    """P = stride."""
    activation: str = "gelu"
    use_revin: bool = True
    circular_patch_embedding: bool = True
    """authors' circular token-embedding padding."""
    gaussian: bool = False
    """False: PatchTST (MSE on the wrench); True: PatchTST-Gaussian (mu + logvar heads, Gaussian NLL)."""
    logvar_min: float = -10.0
    logvar_max: float = 2.0

    @property
    def n_patches(self) -> int:
        return (self.seq_len - self.patch_len) // self.patch_len + 2

    @property
    def probabilistic(self) -> bool:
        return self.gaussian


@dataclass(frozen=True)
class ITransformerConfig(BaselineConfig):
    """iTransformer: one token per input variate (Linear(L -> D)), encoder over variates, modified RevIN,
    channel-mixing projection 4n -> 6, Linear(D -> T)."""

    d_model: int = 128
    n_heads: int = 8
    e_layers: int = 2
    d_ff: int = 512
    activation: str = "gelu"
    use_revin: bool = True
