"""FDN hyperparameters and ablation switches as one frozen, validated dataclass.

Defaults reproduce the authors' FDN (digest §1.0, 1,950,178 parameters for ``n_joints=6``). Every ablation of the
paper's Table V is a field value, and each place where the authors' code has a questionable detail (digest §7) is
a named option whose default keeps the authors' behaviour.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["FDNConfig", "ABLATIONS", "MODALITIES"]

#: Time-varying input modalities, in input-channel order (each ``n_joints`` wide); ``q0`` follows them.
MODALITIES: tuple[str, ...] = ("dq", "qdot", "qddot", "u")

#: Table V ablations as overrides of the default config (name -> field overrides).
ABLATIONS: dict[str, dict[str, Any]] = {
    "full": {},
    "wo_fef": {"use_fef": False},
    "wo_fef_w": {"fef_weighting": False},
    "wo_fef_moe": {"fef_weighting": False, "n_filters": 1},
    "wo_fpf": {"use_fpf": False},
    "wo_modspec": {"modality_specific": False},
    "wo_trdhead": {"trend_head": False},
    "wo_reshead": {"residual_head": False},
}


@dataclass(frozen=True)
class FDNConfig:
    """All FDN hyperparameters (units in the field docs; shapes use B batch, L history, T horizon, n joints).

    Inputs are ``(B, L, 5n)`` = ``[dq, qdot, qddot, u, q0]`` (each ``n`` channels), outputs ``(B, T, n_outputs)``.
    """

    # --- sizes ---
    n_joints: int = 6
    """n, joints per modality (6 for the hydraulic arm, 7 for RH20T pretraining with masks)."""
    seq_len: int = 100
    """L, input history length in samples."""
    pred_len: int = 100
    """T, forecast horizon in samples."""
    n_outputs: int = 6
    """wrench channels (fx, fy, fz, mx, my, mz)."""
    d_model: int = 128
    """D, token width of the PatchTST encoders."""
    n_heads: int = 8
    """attention heads (head width d_model / n_heads)."""
    e_layers: int = 2
    """encoder layers per modality encoder."""
    d_ff: int = 512
    """feed-forward width of each encoder layer."""
    dropout: float = 0.2
    """dropout probability everywhere (embedding, attention, FFN, q0 MLP, heads)."""
    activation: str = "gelu"
    """encoder FFN and q0-MLP activation: 'gelu' (exact erf form) or 'relu'."""
    patch_len: int = 24
    """P = S, patch length and stride in samples (non-overlapping patches)."""
    q0_hidden: int = 128
    """hidden width of the q0 LayerNorm-MLP."""
    # --- frequency layers ---
    n_filters: int = 32
    """M, number of FEF expert filters."""
    cutoff_hz: float = 1.0
    """f_c, trend/residual split frequency in Hz (FPF low-pass and band-pass lower edge)."""
    denoise_cutoff_hz: float = 15.0
    """f_c^dn, upper edge of the residual band-pass in Hz (also the w/o-head low-pass)."""
    fs_hz: float = 100.0
    """sampling rate in Hz."""
    filter_order: int = 8
    """r, order of the Butterworth magnitude response of FPF."""
    # --- residual head ---
    logvar_min: float = -10.0
    """lower clamp of the predicted log-variance (normalised units squared, natural log)."""
    logvar_max: float = 2.0
    """upper clamp of the predicted log-variance."""
    sample_logvar_max: float = 3.0
    """clamp applied to the log-variance inside the sampler (the authors' value; no effect after logvar_max)."""
    # --- ablation switches (paper Table V) ---
    use_revin: bool = True
    """modified RevIN: normalise inputs over time, de-normalise encoder latents."""
    use_fef: bool = True
    """False = 'w/o FEF': the frequency enhancement filter is not built and not applied."""
    fef_weighting: bool = True
    """False = 'w/o FEF-W': uniform average of the M filters (no gate). With n_filters=1: 'w/o FEF-MoE'."""
    use_fpf: bool = True
    """False = 'w/o FPF': trend and residual mean are not filtered."""
    modality_specific: bool = True
    """False = 'w/o ModSpec': one shared PatchTST encoder over all 4n time-varying channels."""
    trend_head: bool = True
    """False = 'w/o TrdHead': trend is zero; the residual distribution models the full wrench (mu low-passed)."""
    residual_head: bool = True
    """False = 'w/o ResHead': mu/logvar/sample are zero; the trend models the full wrench (low-passed)."""
    mask_u: bool = False
    """u masking for pretraining: u zeroed, RevIN skipped for it, its encoder frozen and not run (zero latents)."""
    # --- named improvements over the authors' code (defaults = authors) ---
    circular_patch_embedding: bool = True
    """True = authors: the patch-token Conv1d pads circularly (newest patch wraps into the oldest token);
    False pads with zeros."""
    sample_at_inference: bool = True
    """True = authors: forward() draws the Gaussian residual sample in eval mode too; False skips the randn."""
    filter_residual_variance: bool = False
    """False = authors: the variance is that of white, unfiltered noise. True: the sample noise is band-passed
    with the residual FPF and the returned logvar is that filtered noise's exact marginal variance."""
    init: str = "authors"
    """'authors' = digest §1.9 (N(0, 0.01^2) weights, softplus^-1(1) FEF kernels); 'pytorch' = module defaults."""
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    """free-form, ignored metadata carried through to_dict (e.g. a note)."""

    def __post_init__(self) -> None:
        _check_positive_int(self, ("n_joints", "seq_len", "pred_len", "n_outputs", "d_model", "n_heads", "e_layers",
                                   "d_ff", "patch_len", "q0_hidden", "n_filters", "filter_order"))
        if self.d_model % self.n_heads:
            raise ValueError(f"FDNConfig.d_model={self.d_model} is not divisible by n_heads={self.n_heads}")
        if self.patch_len > self.seq_len:
            raise ValueError(f"FDNConfig.patch_len={self.patch_len} exceeds seq_len={self.seq_len}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"FDNConfig.dropout={self.dropout} must be in [0, 1)")
        if self.activation not in ("gelu", "relu"):
            raise ValueError(f"FDNConfig.activation={self.activation!r} must be 'gelu' or 'relu'")
        if self.init not in ("authors", "pytorch"):
            raise ValueError(f"FDNConfig.init={self.init!r} must be 'authors' or 'pytorch'")
        if self.fs_hz <= 0:
            raise ValueError(f"FDNConfig.fs_hz={self.fs_hz} must be > 0")
        nyquist = self.fs_hz / 2.0
        if not 0.0 < self.cutoff_hz < self.denoise_cutoff_hz <= nyquist:
            raise ValueError(
                f"FDNConfig needs 0 < cutoff_hz ({self.cutoff_hz}) < denoise_cutoff_hz ({self.denoise_cutoff_hz})"
                f" <= fs_hz/2 ({nyquist})"
            )
        if self.logvar_min >= self.logvar_max:
            raise ValueError(f"FDNConfig.logvar_min={self.logvar_min} must be < logvar_max={self.logvar_max}")
        if not (self.trend_head or self.residual_head):
            raise ValueError("FDNConfig: trend_head and residual_head cannot both be False (no output head left)")
        if not isinstance(self.extra, dict):
            raise ValueError(f"FDNConfig.extra must be a dict, got {type(self.extra).__name__}")

    # --- derived sizes ---
    @property
    def n_inputs(self) -> int:
        """5n, input channels ``[dq, qdot, qddot, u, q0]``."""
        return 5 * self.n_joints

    @property
    def n_time_varying(self) -> int:
        """4n, channels that go through RevIN, FEF and the PatchTST encoders."""
        return 4 * self.n_joints

    @property
    def n_patches(self) -> int:
        """N = (L - P) // P + 2 (the last step is replicated P times before patching)."""
        return (self.seq_len - self.patch_len) // self.patch_len + 2

    @property
    def gated_fef(self) -> bool:
        """Whether the FEF has a softmax gate (M > 1 and weighting on)."""
        return self.use_fef and self.fef_weighting and self.n_filters > 1

    def channel_slice(self, modality: str) -> slice:
        """Input-channel slice of a modality name in ``MODALITIES + ('q0',)``."""
        names = (*MODALITIES, "q0")
        if modality not in names:
            raise KeyError(f"unknown modality {modality!r}; expected one of {names}")
        k = names.index(modality)
        return slice(k * self.n_joints, (k + 1) * self.n_joints)

    # --- (de)serialisation ---
    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML-serialisable mapping of every field (round-trips through :meth:`from_dict`)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["extra"] = dict(self.extra)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "FDNConfig") -> FDNConfig:
        """Build from a mapping with strict key and type checks; ``source`` names the file in errors.

        A mapping with a top-level ``model`` section (the layout of ``configs/estimator/fdn.yaml``) is accepted too.
        """
        if not isinstance(data, dict):
            raise TypeError(f"{source}: expected a mapping, got {type(data).__name__}")
        if "model" in data and isinstance(data["model"], dict):
            data = data["model"]
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise KeyError(f"{source}: unknown FDNConfig key(s) {unknown}; valid keys: {sorted(known)}")
        defaults = cls()
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            kwargs[name] = coerce_field(source, "FDNConfig", name, value, getattr(defaults, name))
        return cls(**kwargs)

    @classmethod
    def from_yaml(cls, path_or_relative: str | Path = "estimator/fdn.yaml") -> FDNConfig:
        """Load from a YAML file path or a shipped config name (``configs.load_yaml`` resolves it)."""
        from configs import load_yaml

        return cls.from_dict(load_yaml(path_or_relative), source=str(path_or_relative))

    @classmethod
    def ablation(cls, name: str, **overrides: Any) -> FDNConfig:
        """Config of a Table V ablation by name (see :data:`ABLATIONS`), with further field overrides."""
        if name not in ABLATIONS:
            raise KeyError(f"unknown FDN ablation {name!r}; expected one of {sorted(ABLATIONS)}")
        return cls.from_dict({**ABLATIONS[name], **overrides}, source=f"ablation {name!r}")

    def replace(self, **changes: Any) -> FDNConfig:
        """Copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def _check_positive_int(cfg: FDNConfig, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"FDNConfig.{name}={value!r} must be a positive int")


def coerce_field(source: str, cls_name: str, name: str, value: Any, default: Any) -> Any:
    """Check a config value against the type of its field's default (the strict YAML/JSON loading of every model
    config): bool, int, float (ints accepted), str, tuple of ints, mapping; raises ``TypeError`` naming
    ``source: cls_name.name``."""
    where = f"{source}: {cls_name}.{name}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise TypeError(f"{where} must be a bool, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{where} must be an int, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError(f"{where} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise TypeError(f"{where} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or not all(isinstance(v, int) and not isinstance(v, bool)
                                                          for v in value):
            raise TypeError(f"{where} must be a list of ints, got {value!r}")
        return tuple(value)
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise TypeError(f"{where} must be a mapping, got {value!r}")
        return dict(value)
    return value
