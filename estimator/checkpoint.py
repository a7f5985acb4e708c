"""Safe checkpoints: weights in safetensors, everything else in JSON; never pickle.

A checkpoint is a directory::

    <ckpt>/checkpoint.json        format, package version, model class + config, normalisation stats,
                                  train-state summary, SHA-256 of every tensor file
    <ckpt>/model.safetensors      model state_dict (parameters and persistent buffers)
    <ckpt>/optimizer.safetensors  (optional, for resuming) optimizer state tensors + torch RNG state
    <ckpt>/optimizer.json         (optional) JSON index: param groups by parameter *name*, non-tensor
                                  state, LR-scheduler state, step/epoch

Loading rebuilds the model from the JSON config and checks the weights file against it key by key
(names, shapes, dtypes) before copying anything; any disagreement raises :class:`CheckpointError`
naming the file and the key. The model-defining fields of ``checkpoint.json`` are sealed in the weights
header (whose SHA-256 checkpoint.json records), so editing either file is detected. ``torch.load``/``pickle``
are never used.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from estimator._version import __version__
from estimator.data import NormStats
from estimator.episodes import umask_file_mode

__all__ = [
    "export_checkpoint",
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "LoadedCheckpoint",
    "save_checkpoint",
    "load_checkpoint",
    "load_training_state",
    "read_checkpoint_json",
    "register_model",
]

CHECKPOINT_FORMAT = "fdn-env-checkpoint"
FORMAT_VERSION = 1
META_FILE = "checkpoint.json"
WEIGHTS_FILE = "model.safetensors"
OPTIM_FILE = "optimizer.safetensors"
OPTIM_INDEX = "optimizer.json"
#: safetensors-header metadata key holding a JSON copy of the checkpoint.json fields that define the model
#: (model_class, model_config, norm_stats, train_state); the weights file's SHA-256 in checkpoint.json covers it.
PROTECTED_KEY = "fdn_env.protected"
PROTECTED_FIELDS = ("model_class", "model_config", "norm_stats", "train_state")


class CheckpointError(ValueError):
    """A checkpoint file is missing, malformed, tampered with, or disagrees with its config."""

    def __init__(self, path: str | os.PathLike[str], problem: str, key: str | None = None) -> None:
        self.path = str(path)
        self.key = key
        where = f"{self.path}" + (f" [key {key!r}]" if key is not None else "")
        super().__init__(f"{where}: {problem}")


# ----------------------------------------------------------------------------------------------
# Model registry: model class name -> (config from dict, build model from config)
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _ModelEntry:
    config_from_dict: Callable[[dict, str], Any]
    build: Callable[[Any], torch.nn.Module]


def _fdn_entry() -> _ModelEntry:
    from estimator.models.fdn import FDN
    from estimator.models.fdn_config import FDNConfig

    return _ModelEntry(lambda d, src: FDNConfig.from_dict(d, source=src), FDN)


_REGISTRY: dict[str, Callable[[], _ModelEntry]] = {"FDN": _fdn_entry}


def register_model(
    name: str, config_from_dict: Callable[[dict, str], Any], build: Callable[[Any], torch.nn.Module]
) -> None:
    """Make another model class loadable: ``config_from_dict(data, source) -> config``, ``build(config) -> module``.

    The config object must provide ``to_dict()``.
    """
    entry = _ModelEntry(config_from_dict, build)
    _REGISTRY[name] = lambda: entry


def _register_baselines() -> None:
    """Register the baseline model classes of :mod:`estimator.models.registry` (idempotent, imports lazily)."""
    from estimator.models.registry import checkpoint_builders

    for class_name, (config_from_dict, build) in checkpoint_builders().items():
        _REGISTRY.setdefault(class_name, lambda c=config_from_dict, b=build: _ModelEntry(c, b))


def _entry(name: str, path: Path) -> _ModelEntry:
    if name not in _REGISTRY:
        _register_baselines()
    if name not in _REGISTRY:
        raise CheckpointError(path, f"unknown model class {name!r}; known: {sorted(_REGISTRY)}", key="model_class")
    return _REGISTRY[name]()


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _atomic_write_text(path: Path, text: str) -> None:
    from estimator.episodes import atomic_write_text

    atomic_write_text(path, text)


def _atomic_save_tensors(path: Path, tensors: dict[str, torch.Tensor], metadata: dict[str, str]) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        seen: set[int] = set()
        arrays = {}
        for k, v in tensors.items():  # tensors sharing storage (e.g. gpytorch constraint buffers) are copied apart
            v = v.detach().cpu()
            ptr = v.untyped_storage().data_ptr() if v.numel() else -1
            arrays[k] = v.clone() if ptr in seen else v.contiguous()
            seen.add(ptr)
        save_file(arrays, tmp, metadata=metadata)
        os.chmod(tmp, umask_file_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _json_ready(value: Any, where: str) -> Any:
    """Recursively convert tuples to lists and check that everything is JSON-serialisable."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where}: non-finite float {value!r} cannot be stored in a checkpoint")
        return value
    if isinstance(value, torch.Tensor) and value.numel() == 1:
        return value.item()
    raise TypeError(f"{where}: {type(value).__name__} is not JSON-serialisable")


def _resolve_dir(path: str | os.PathLike[str]) -> Path:
    """A checkpoint directory from a directory, its ``checkpoint.json`` or a shipped name (``"default"``)."""
    from estimator.weights import resolve_checkpoint

    path = resolve_checkpoint(path)
    if path.is_file() and path.name == META_FILE:
        return path.parent
    if path.is_file():
        hint = f" (its directory {str(path.parent)!r} may be the checkpoint)" if (path.parent / META_FILE).is_file() \
            else ""
        raise CheckpointError(path, f"is a file, but a checkpoint is a directory holding {META_FILE} and "
                              f"{WEIGHTS_FILE}{hint}")
    if not path.is_dir():
        raise CheckpointError(path, "checkpoint directory not found")
    return path


def read_checkpoint_json(path: str | os.PathLike[str]) -> dict:
    """Parse and check ``checkpoint.json`` of checkpoint directory ``path`` (no tensors are read)."""
    directory = _resolve_dir(path)
    meta_path = directory / META_FILE
    if not meta_path.is_file():
        raise CheckpointError(meta_path, "missing (not a checkpoint directory)")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(meta_path, f"not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise CheckpointError(meta_path, "top level must be a JSON object")
    if meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(meta_path, f"format is {meta.get('format')!r}, expected {CHECKPOINT_FORMAT!r}",
                              key="format")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            meta_path, f"format_version {meta.get('format_version')!r} is not supported (expected {FORMAT_VERSION})",
            key="format_version",
        )
    for key in ("model_class", "model_config", "norm_stats", "files"):
        if key not in meta:
            raise CheckpointError(meta_path, "required field is missing", key=key)
    return meta


def _verify_hash(directory: Path, meta: dict, name: str) -> Path:
    meta_path = directory / META_FILE
    files = meta["files"]
    if name not in files or not isinstance(files[name], dict) or "sha256" not in files[name]:
        raise CheckpointError(meta_path, f"no sha256 recorded for {name}", key=f"files.{name}")
    path = directory / name
    if not path.is_file():
        raise CheckpointError(path, "file is missing")
    got = _sha256(path)
    if got != files[name]["sha256"]:
        recorded = files[name]["sha256"][:12]
        raise CheckpointError(path, f"sha256 {got[:12]}… does not match checkpoint.json ({recorded}…): the file was "
                              "modified or belongs to another checkpoint")
    return path


def _read_header(path: Path) -> dict[str, tuple[tuple[int, ...], str]]:
    """Tensor names -> (shape, dtype string) from the safetensors header (no data loaded)."""
    try:
        with safe_open(str(path), framework="pt") as fh:
            out = {}
            for key in fh.keys():
                sl = fh.get_slice(key)
                out[key] = (tuple(sl.get_shape()), str(sl.get_dtype()))
            return out
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(path, f"not a readable safetensors file ({exc})") from None


_DTYPE_NAMES = {
    torch.float32: "F32", torch.float64: "F64", torch.float16: "F16", torch.bfloat16: "BF16",
    torch.int64: "I64", torch.int32: "I32", torch.int16: "I16", torch.int8: "I8", torch.uint8: "U8", torch.bool: "BOOL",
}


def _validate_state(path: Path, header: dict, expected: dict[str, torch.Tensor]) -> None:
    missing = sorted(set(expected) - set(header))
    if missing:
        raise CheckpointError(path, f"tensor missing for the config's model ({len(missing)} missing)", key=missing[0])
    unexpected = sorted(set(header) - set(expected))
    if unexpected:
        raise CheckpointError(path, f"tensor not in the config's model ({len(unexpected)} unexpected)",
                              key=unexpected[0])
    for key, tensor in expected.items():
        shape, dtype = header[key]
        if shape != tuple(tensor.shape):
            raise CheckpointError(path, f"shape {list(shape)} but the config's model expects {list(tensor.shape)}",
                                  key=key)
        want = _DTYPE_NAMES.get(tensor.dtype, str(tensor.dtype))
        if dtype != want:
            raise CheckpointError(path, f"dtype {dtype} but the config's model expects {want}", key=key)


def _first_difference(a: Any, b: Any, where: str) -> str | None:
    """Dotted path of the first place where JSON values ``a`` and ``b`` differ, or None when equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                return f"{where}.{key}"
            found = _first_difference(a[key], b[key], f"{where}.{key}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _first_difference(x, y, f"{where}[{i}]")
            if found:
                return found
        return None
    return None if (a == b and type(a) is type(b)) or (isinstance(a, int | float) and not isinstance(a, bool)
                                                      and isinstance(b, int | float) and a == b) else where


def _verify_protected(weights: Path, meta_path: Path, meta: dict) -> None:
    """Refuse a checkpoint.json whose model-defining fields differ from the copy sealed in the weights file."""
    try:
        with safe_open(str(weights), framework="pt") as fh:
            header_meta = fh.metadata() or {}
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(weights, f"not a readable safetensors file ({exc})") from None
    if PROTECTED_KEY not in header_meta:
        raise CheckpointError(weights, "no integrity record of checkpoint.json in the weights header (written by an "
                              "older version or by hand); re-save the checkpoint", key=PROTECTED_KEY)
    try:
        sealed = json.loads(header_meta[PROTECTED_KEY])
    except json.JSONDecodeError as exc:
        raise CheckpointError(weights, f"integrity record is not valid JSON ({exc})", key=PROTECTED_KEY) from None
    for name in PROTECTED_FIELDS:
        found = _first_difference(sealed.get(name), meta.get(name), name)
        if found:
            raise CheckpointError(meta_path, "field differs from the value sealed in model.safetensors when the "
                                  "checkpoint was saved: checkpoint.json was modified", key=found)


# ----------------------------------------------------------------------------------------------
# save
# ----------------------------------------------------------------------------------------------


def _optimizer_payload(
    model: torch.nn.Module, optimizer: torch.optim.Optimizer
) -> tuple[dict[str, torch.Tensor], dict]:
    """Optimizer state keyed by parameter name (tensors) + a JSON index."""
    names = {id(p): n for n, p in model.named_parameters()}
    state = optimizer.state_dict()
    flat_params = [p for g in optimizer.param_groups for p in g["params"]]
    id_to_name = {}
    for idx, p in enumerate(flat_params):
        if id(p) not in names:
            raise ValueError("optimizer holds a parameter that is not part of the model")
        id_to_name[idx] = names[id(p)]
    tensors: dict[str, torch.Tensor] = {}
    param_state: dict[str, dict] = {}
    for idx, entries in state["state"].items():
        pname = id_to_name[idx]
        record: dict[str, Any] = {}
        for key, value in entries.items():
            if isinstance(value, torch.Tensor):
                tname = f"state/{pname}/{key}"
                tensors[tname] = value
                record[key] = {"tensor": tname}
            else:
                record[key] = {"value": _json_ready(value, f"optimizer.state.{pname}.{key}")}
        param_state[pname] = record
    groups = []
    for g in state["param_groups"]:
        group = {k: v for k, v in g.items() if k != "params"}
        group["params"] = [id_to_name[i] for i in g["params"]]
        groups.append(_json_ready(group, "optimizer.param_groups"))
    index = {"class": type(optimizer).__name__, "param_groups": groups, "state": param_state}
    return tensors, index


def save_checkpoint(
    directory: str | os.PathLike[str],
    model: torch.nn.Module,
    model_config: Any,
    norm_stats: NormStats,
    train_state: dict | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    scheduler: Any | None = None,
    model_class: str = "FDN",
    extra: dict | None = None,
) -> Path:
    """Write a checkpoint directory (created if needed; files replaced atomically).

    Args:
        directory: output directory.
        model: the network; its ``state_dict()`` is stored.
        model_config: config object with ``to_dict()`` (e.g. ``FDNConfig``) or a plain dict.
        norm_stats: training normalisation statistics.
        train_state: JSON-serialisable summary (epoch, step, losses, seed, train/test split, ...).
        optimizer, scheduler: when given, their state (and the torch RNG state) is stored for resuming.
        model_class: registry name used to rebuild the model.
        extra: more JSON-serialisable metadata.

    Returns:
        the checkpoint directory.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    config_dict = model_config.to_dict() if hasattr(model_config, "to_dict") else dict(model_config)
    tag = {"format": CHECKPOINT_FORMAT, "package_version": __version__}
    protected = {
        "model_class": model_class,
        "model_config": _json_ready(config_dict, "model_config"),
        "norm_stats": norm_stats.to_dict(),
        "train_state": _json_ready(train_state or {}, "train_state"),
    }
    weights = directory / WEIGHTS_FILE
    sealed = {**tag, PROTECTED_KEY: json.dumps(protected, sort_keys=True)}
    _atomic_save_tensors(weights, dict(model.state_dict()), sealed)
    files = {WEIGHTS_FILE: {"sha256": _sha256(weights)}}
    if optimizer is not None:
        tensors, index = _optimizer_payload(model, optimizer)
        tensors["rng/torch"] = torch.get_rng_state()
        index["scheduler"] = None if scheduler is None else {
            "class": type(scheduler).__name__, "state": _json_ready(scheduler.state_dict(), "scheduler")
        }
        index["train_state"] = _json_ready(train_state or {}, "train_state")
        optim_path = directory / OPTIM_FILE
        _atomic_save_tensors(optim_path, tensors, tag)
        _atomic_write_text(directory / OPTIM_INDEX, json.dumps(index, indent=1))
        files[OPTIM_FILE] = {"sha256": _sha256(optim_path)}
        files[OPTIM_INDEX] = {"sha256": _sha256(directory / OPTIM_INDEX)}
    else:
        for stale in (OPTIM_FILE, OPTIM_INDEX):
            if (directory / stale).exists():
                (directory / stale).unlink()
    meta = {
        "format": CHECKPOINT_FORMAT,
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "torch_version": torch.__version__,
        **protected,
        "n_parameters": int(sum(p.numel() for p in model.parameters())),
        "extra": _json_ready(extra or {}, "extra"),
        "files": files,
    }
    _atomic_write_text(directory / META_FILE, json.dumps(meta, indent=1))
    return directory


# ----------------------------------------------------------------------------------------------
# load
# ----------------------------------------------------------------------------------------------


@dataclass
class LoadedCheckpoint:
    """A validated checkpoint: the rebuilt model (eval mode, on CPU) and its metadata."""

    model: torch.nn.Module
    config: Any
    norm_stats: NormStats
    meta: dict
    directory: Path
    train_state: dict = field(default_factory=dict)


def load_checkpoint(path: str | os.PathLike[str], model_overrides: dict | None = None) -> LoadedCheckpoint:
    """Load and validate a checkpoint directory (or its ``checkpoint.json``).

    Checks, in order: JSON format/version/required fields; the weight file's SHA-256; the config
    builds a model; the weights' tensor names, shapes and dtypes equal that model's state_dict; the
    model-defining JSON fields (model class, config, normalisation stats, train state) equal the copy sealed
    in the weights header at save time (so an edited ``checkpoint.json`` is refused, naming the field).

    Args:
        path: checkpoint directory or its ``checkpoint.json``.
        model_overrides: config fields to change that do not affect weights (e.g.
            ``{"sample_at_inference": False}``).

    Raises:
        CheckpointError: naming the file and the offending key.
    """
    directory = _resolve_dir(path)
    meta = read_checkpoint_json(directory)
    meta_path = directory / META_FILE
    entry = _entry(meta["model_class"], meta_path)
    config_data = dict(meta["model_config"])
    if model_overrides:
        config_data.update(model_overrides)
    try:
        config = entry.config_from_dict(config_data, f"{meta_path}:model_config")
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(meta_path, f"invalid model_config ({exc})", key="model_config") from None
    try:
        norm_stats = NormStats.from_dict(meta["norm_stats"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(meta_path, f"invalid norm_stats ({exc})", key="norm_stats") from None
    weights = _verify_hash(directory, meta, WEIGHTS_FILE)
    model = entry.build(config)
    expected = model.state_dict()
    _validate_state(weights, _read_header(weights), expected)
    _verify_protected(weights, meta_path, meta)
    n_in = getattr(config, "n_inputs", None)
    if n_in is not None and norm_stats.mean_i.shape[0] != n_in:
        raise CheckpointError(meta_path, f"norm_stats has {norm_stats.mean_i.shape[0]} inputs, config {n_in}",
                              key="norm_stats.mean_i")
    state = load_file(str(weights))
    model.load_state_dict(state, strict=True)
    model.eval()
    return LoadedCheckpoint(model, config, norm_stats, meta, directory, dict(meta.get("train_state", {})))


def load_training_state(
    path: str | os.PathLike[str],
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler: Any | None = None,
    restore_rng: bool = True,
) -> dict:
    """Restore optimizer (and scheduler, torch RNG) state saved with :func:`save_checkpoint` into live objects.

    ``model`` must already hold the checkpoint's weights (see :func:`load_checkpoint`); parameters are
    matched by name. Returns the stored ``train_state`` dict.
    """
    directory = _resolve_dir(path)
    meta = read_checkpoint_json(directory)
    if OPTIM_FILE not in meta["files"]:
        raise CheckpointError(directory / META_FILE, "checkpoint has no optimizer state (saved without it)",
                              key=f"files.{OPTIM_FILE}")
    tensor_path = _verify_hash(directory, meta, OPTIM_FILE)
    index_path = _verify_hash(directory, meta, OPTIM_INDEX)
    try:
        index = json.loads(index_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(index_path, f"not valid JSON ({exc})") from None
    try:
        tensors = load_file(str(tensor_path))
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(tensor_path, f"not a readable safetensors file ({exc})") from None
    if index.get("class") != type(optimizer).__name__:
        raise CheckpointError(index_path, f"optimizer class {index.get('class')!r} != {type(optimizer).__name__!r}",
                              key="class")
    names = {n: p for n, p in model.named_parameters()}
    live_ids = {id(p): i for i, p in enumerate(p for g in optimizer.param_groups for p in g["params"])}
    groups_json = index["param_groups"]
    if len(groups_json) != len(optimizer.param_groups):
        raise CheckpointError(index_path, f"{len(groups_json)} param groups, optimizer has "
                              f"{len(optimizer.param_groups)}", key="param_groups")
    groups, name_to_idx = [], {}
    for gi, (gj, live) in enumerate(zip(groups_json, optimizer.param_groups, strict=True)):
        live_names = [n for n, p in names.items() if any(p is q for q in live["params"])]
        if sorted(gj["params"]) != sorted(live_names):
            bad = sorted(set(gj["params"]) ^ set(live_names))
            raise CheckpointError(index_path, "parameter set of the group differs from the live optimizer",
                                  key=f"param_groups[{gi}].{bad[0]}")
        for n in gj["params"]:
            name_to_idx[n] = live_ids[id(names[n])]
        group = dict(gj)
        group["params"] = [name_to_idx[n] for n in gj["params"]]
        if "betas" in group:
            group["betas"] = tuple(group["betas"])
        groups.append(group)
    state: dict[int, dict] = {}
    for pname, record in index["state"].items():
        if pname not in name_to_idx:
            raise CheckpointError(index_path, "state for a parameter the optimizer does not hold", key=pname)
        entry: dict[str, Any] = {}
        for key, spec in record.items():
            if "tensor" in spec:
                if spec["tensor"] not in tensors:
                    raise CheckpointError(tensor_path, "tensor named in optimizer.json is missing", key=spec["tensor"])
                value = tensors[spec["tensor"]]
                if key != "step" and value.shape != names[pname].shape:
                    raise CheckpointError(tensor_path, f"shape {list(value.shape)} != parameter "
                                          f"{list(names[pname].shape)}", key=spec["tensor"])
                entry[key] = value
            else:
                entry[key] = spec["value"]
        state[name_to_idx[pname]] = entry
    optimizer.load_state_dict({"state": state, "param_groups": groups})
    if scheduler is not None:
        sched = index.get("scheduler")
        if sched is None:
            raise CheckpointError(index_path, "no scheduler state stored", key="scheduler")
        if sched["class"] != type(scheduler).__name__:
            raise CheckpointError(index_path, f"scheduler class {sched['class']!r} != {type(scheduler).__name__!r}",
                                  key="scheduler.class")
        scheduler.load_state_dict(sched["state"])
    if restore_rng and "rng/torch" in tensors:
        torch.set_rng_state(tensors["rng/torch"])
    return dict(index.get("train_state", {}))


def export_checkpoint(source: str | os.PathLike[str], directory: str | os.PathLike[str]) -> Path:
    """Copy checkpoint ``source`` to ``directory`` for inference only: weights and metadata, no optimizer state.

    The copy is re-sealed by :func:`save_checkpoint` (its ``checkpoint.json`` covered by the weights' header like
    any checkpoint) and validated by loading it back; its ``train_state`` (split, train config, history) is kept,
    so a shipped checkpoint still says how it was trained.
    """
    loaded = load_checkpoint(source)
    out = save_checkpoint(directory, loaded.model, loaded.config, loaded.norm_stats, train_state=loaded.train_state,
                          model_class=str(loaded.meta.get("model_class", "FDN")),
                          extra=loaded.meta.get("extra") or None)
    load_checkpoint(out)
    return out
