"""Model registry: one name per trainable model (FDN and the ten baselines) -> config class, builder, shipped YAML.

``fdn train --model NAME`` / ``TrainConfig.model`` and ``fdn benchmark`` look models up here; checkpoints record the
``class_name`` so that :func:`estimator.checkpoint.load_checkpoint` can rebuild any of them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from torch import nn

__all__ = ["ModelSpec", "MODEL_SPECS", "get_spec", "build_model", "checkpoint_builders"]


@dataclass(frozen=True)
class ModelSpec:
    """How to build and describe one model.

    Attributes:
        name: registry key (CLI / YAML name). label: display name in tables (the paper's).
        class_name: checkpoint ``model_class``. yaml: shipped config (``configs/estimator/<yaml>``).
        kind: 'fdn', 'point', 'seq2point' or 'seq2seq'. family: table grouping (paper §IV-C).
    """

    name: str
    label: str
    class_name: str
    yaml: str
    kind: str
    family: str
    config_cls: Callable[[], type]
    model_cls: Callable[[], type]

    def config_from_dict(self, data: dict, source: str | None = None) -> Any:
        cls = self.config_cls()
        return cls.from_dict(data, source=source or self.yaml)

    def load_config(self, path: str | None = None, overrides: dict | None = None) -> Any:
        """Config from the YAML (``path`` or the shipped one) with field overrides."""
        from configs import load_yaml

        data = dict(load_yaml(path or self.yaml))
        data = dict(data.get("model", data))
        data.update(overrides or {})
        return self.config_from_dict(data, source=f"{path or self.yaml} + overrides")

    def authors_train(self) -> dict:
        """The authors' training overrides of this model (the YAML's ``train`` section, e.g. its learning rate)."""
        from configs import load_yaml

        return dict(load_yaml(self.yaml).get("train", {}) or {})


def _lazy(module: str, attr: str) -> Callable[[], type]:
    def get() -> type:
        import importlib

        return getattr(importlib.import_module(module), attr)

    return get


_B = "estimator.models.baselines"
_C = f"{_B}.config"
MODEL_SPECS: dict[str, ModelSpec] = {
    spec.name: spec
    for spec in (
        ModelSpec("fdn", "FDN", "FDN", "estimator/fdn.yaml", "fdn", "FDN",
                  _lazy("estimator.models.fdn_config", "FDNConfig"), _lazy("estimator.models.fdn", "FDN")),
        ModelSpec("minn", "MINN", "MINN", "estimator/minn.yaml", "point", "point-to-point",
                  _lazy(_C, "MINNConfig"), _lazy(f"{_B}.point", "MINN")),
        ModelSpec("rbf", "RBF", "RBFNetwork", "estimator/rbf.yaml", "point", "point-to-point",
                  _lazy(_C, "RBFConfig"), _lazy(f"{_B}.point", "RBFNetwork")),
        ModelSpec("gpr", "GPR", "SparseGPR", "estimator/gpr.yaml", "point", "point-to-point",
                  _lazy(_C, "GPRConfig"), _lazy(f"{_B}.gpr", "SparseGPR")),
        ModelSpec("lstm", "LSTM", "LSTMEstimator", "estimator/lstm.yaml", "seq2point", "sequence-to-point",
                  _lazy(_C, "LSTMConfig"), _lazy(f"{_B}.seq2point", "LSTMEstimator")),
        ModelSpec("cnn", "CNN", "CNNEstimator", "estimator/cnn.yaml", "seq2point", "sequence-to-point",
                  _lazy(_C, "CNNConfig"), _lazy(f"{_B}.seq2point", "CNNEstimator")),
        ModelSpec("lstm_ed", "LSTM-ED", "LSTMEncDec", "estimator/lstm_ed.yaml", "seq2seq", "sequence-to-sequence",
                  _lazy(_C, "LSTMEncDecConfig"), _lazy(f"{_B}.seq2seq", "LSTMEncDec")),
        ModelSpec("transformer", "Transformer", "TransformerEncDec", "estimator/transformer.yaml", "seq2seq",
                  "sequence-to-sequence", _lazy(_C, "TransformerConfig"), _lazy(f"{_B}.seq2seq", "TransformerEncDec")),
        ModelSpec("patchtst", "PatchTST", "PatchTST", "estimator/patchtst.yaml", "seq2seq", "sequence-to-sequence",
                  _lazy(_C, "PatchTSTConfig"), _lazy(f"{_B}.patchtst", "PatchTST")),
        ModelSpec("patchtst_gaussian", "PatchTST-Gaussian", "PatchTST", "estimator/patchtst_gaussian.yaml", "seq2seq",
                  "sequence-to-sequence", _lazy(_C, "PatchTSTConfig"), _lazy(f"{_B}.patchtst", "PatchTST")),
        ModelSpec("itransformer", "iTransformer", "ITransformer", "estimator/itransformer.yaml", "seq2seq",
                  "sequence-to-sequence", _lazy(_C, "ITransformerConfig"), _lazy(f"{_B}.itransformer", "ITransformer")),
    )
}

#: the ten baselines, in the paper's table order
BASELINES: tuple[str, ...] = tuple(k for k in MODEL_SPECS if k != "fdn")


def get_spec(name: str) -> ModelSpec:
    if name not in MODEL_SPECS:
        raise KeyError(f"unknown model {name!r}; expected one of {sorted(MODEL_SPECS)}")
    return MODEL_SPECS[name]


def build_model(name: str, config: Any, seed: int | None = None) -> nn.Module:
    """Instantiate registry model ``name`` with ``config`` (initialised from ``seed``)."""
    return get_spec(name).model_cls()(config, seed=seed)


def checkpoint_builders() -> dict[str, tuple[Callable[[dict, str], Any], Callable[[Any], nn.Module]]]:
    """``model_class -> (config_from_dict(data, source), build(config))`` for every baseline class."""
    out = {}
    for spec in MODEL_SPECS.values():
        if spec.class_name == "FDN" or spec.class_name in out:
            continue
        out[spec.class_name] = (lambda d, src, s=spec: s.config_cls().from_dict(d, source=src),
                                lambda cfg, s=spec: s.model_cls()(cfg))
    return out
