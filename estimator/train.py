"""Train FDN or a baseline on episode records (``fdn train``), readable top to bottom.

1. load the dataset and run the episode pipeline (physical units);
2. split by episode (paper rule or explicit lists) and compute normalisation statistics on the
   TRAINING episodes only;
3. windows (L = T = 100, stride from the profile) with per-window 1 Hz trend/residual targets;
4. Adam + one-cycle LR (stepped every iteration), gradient clipping, the FDN loss
   (MSE on the trend + Gaussian NLL on the residual, :mod:`estimator.losses`);
5. a checkpoint every epoch (safetensors + JSON, resumable), TensorBoard scalars, a progress bar;
6. at the end: test-split metrics at t_delay 100 ms and 1000 ms, the constant-predictor baseline,
   and a reconstruction figure.

Profiles: ``configs/estimator/train_paper.yaml`` (the authors' settings) and ``train_quick.yaml``
(a CPU-sized run, see its comments). After a few steps the measured samples/s and the estimated training time
are printed.

``TrainConfig.model`` picks the network from :mod:`estimator.models.registry` (``fdn`` or a baseline such as
``patchtst``); the loop, optimiser, schedule, seeds and checkpoints are the same for all. Baselines bring their own
objective (``model.training_loss(batch)``) and see ``x' = [q, q̇, q̈, u]`` derived from the same 5n-channel input.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from estimator.checkpoint import load_checkpoint, load_training_state, save_checkpoint
from estimator.data import (
    EpisodeArrays,
    WindowDataset,
    WindowLoader,
    checkpoint_u_kind,
    common_u_kind,
    compute_norm_stats,
    prepare_dataset,
    select,
    split_episodes,
)
from estimator.provenance import runtime

__all__ = ["TrainConfig", "TrainResult", "train", "build_model_config", "set_seed"]

PROFILES = {"quick": "estimator/train_quick.yaml", "paper": "estimator/train_paper.yaml"}
#: steps after which the measured throughput and the remaining training time are printed
ESTIMATE_AFTER_STEPS = 10


def _duration(seconds: float) -> str:
    """'42 s', '12.5 min' or '3.2 h'."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


@dataclass
class TrainConfig:
    """Everything a training run needs (one field = one knob; YAML profiles set them)."""

    data_dir: str = ""
    """directory of episode records (``manifest.json`` + ``*.episode.safetensors``)."""
    out_dir: str = "runs/fdn"
    """output directory: ``checkpoints/E<k>/``, ``tb/`` (TensorBoard), ``metrics.json``, ``reconstruction.png``."""
    profile: str = "paper"
    """name of the profile the values came from (informational)."""
    model: str = "fdn"
    """network: ``fdn`` or a baseline of :data:`estimator.models.registry.MODEL_SPECS` (e.g. ``patchtst``)."""
    model_config: str = "estimator/fdn.yaml"
    """model config: a shipped config name or a YAML path (for a baseline, the FDN default means the baseline's
    shipped YAML, e.g. ``estimator/patchtst.yaml``)."""
    model_overrides: dict[str, Any] = field(default_factory=dict)
    """model config fields to override (e.g. a tiny model for tests)."""
    ablation: str = "full"
    """Table V ablation name (``estimator.models.fdn_config.ABLATIONS``), e.g. ``wo_reshead`` (FDN only)."""
    seed: int = 0
    """seed of python/numpy/torch, the model initialisation and the window order."""
    epochs: int = 5
    """passes over the training windows."""
    batch_size: int = 64
    """windows per optimisation step."""
    lr: float = 1e-4
    """peak learning rate of the one-cycle schedule (Adam)."""
    pct_start: float = 0.3
    """fraction of the steps spent increasing the LR (torch OneCycleLR default)."""
    grad_clip: float = 1.0
    """max global gradient norm (``clip_grad_norm_``)."""
    window_stride: int = 1
    """step between training window starts (authors: 1; the quick profile: 10)."""
    max_steps_per_epoch: int | None = None
    """cap on optimisation steps per epoch (None = all windows); the one-cycle schedule spans the capped run."""
    seq_len: int = 100
    """L, history length in samples (must match the model config)."""
    pred_len: int = 100
    """T, horizon in samples (must match the model config)."""
    test_episodes: list[str] | None = None
    """explicit test episode names; None = the paper's rule (2 soft + 2 stiff incl. the longest / most extreme)."""
    train_episodes: list[str] | None = None
    """explicit training episode names; None = every episode not in the test set."""
    norm_min_std: float = 1e-6
    """lower bound on every normalisation std (authors: sqrt(1e-12))."""
    q0_min_std: float | None = None
    """lower bound on the q0 stds (rad); None = ``norm_min_std``."""
    num_threads: int | None = None
    """torch intra-op threads (None = torch default)."""
    device: str = "cpu"
    """torch device of the training steps ('cpu', 'cuda', 'cuda:1'); checkpoints and the final evaluation are on CPU."""
    eval_delays_ms: list[int] = field(default_factory=lambda: [100, 1000])
    """t_delay values (ms) of the final test metrics."""
    eval_batch_size: int = 512
    """windows per forward pass during evaluation."""
    eval_segment_s: float | None = None
    """None = score every stride-1 window of every test episode (the paper). A number limits each test episode to
    its centred segment of that many seconds of windows (CPU budget of the quick profile; printed and recorded)."""
    eval_all_horizons: bool = False
    """also score every horizon step 1..T on the normalised scale (the protocol of the paper's ablation table;
    needs ~windows x T x 6 x 16 bytes of memory)."""
    evaluate: bool = True
    """evaluate on the test split after training."""
    figure: bool = True
    """write ``reconstruction.png`` of a test episode."""
    tensorboard: bool = True
    """write TensorBoard scalars (skipped with a note if tensorboard is not installed)."""
    progress: bool = True
    """show tqdm progress bars."""
    log_every: int = 10
    """steps between TensorBoard/progress-bar updates."""
    init_checkpoint: str | None = None
    """transfer / fine-tuning: start from this checkpoint's weights (a directory or ``"default"``) instead of a
    fresh initialisation. Its model config and its normalisation statistics are reused (as the paper reuses the
    pretraining statistics downstream), so the network keeps the units it was trained in; the optimiser and the
    one-cycle schedule start afresh for this run's data and steps."""
    save_optimizer: bool = True
    """store optimizer/scheduler/RNG state with every epoch checkpoint (needed for resume)."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "window_stride", "seq_len", "pred_len", "log_every", "eval_batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"TrainConfig.{name}={value!r} must be a positive int")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"TrainConfig.lr={self.lr!r} must be a positive number")
        if self.grad_clip <= 0:
            raise ValueError(f"TrainConfig.grad_clip={self.grad_clip!r} must be > 0")
        if self.max_steps_per_epoch is not None and self.max_steps_per_epoch < 1:
            raise ValueError(f"TrainConfig.max_steps_per_epoch={self.max_steps_per_epoch!r} must be >= 1 or None")

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "TrainConfig") -> TrainConfig:
        """Build from a mapping, refusing unknown keys (``source`` names the file in errors)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise KeyError(f"{source}: unknown TrainConfig key(s) {unknown}; valid keys: {sorted(known)}")
        return cls(**data)

    @classmethod
    def from_profile(cls, profile: str = "paper", config_yaml: str | None = None, **overrides: Any) -> TrainConfig:
        """Profile values, then an optional YAML file of overrides, then keyword overrides (None values ignored)."""
        from configs import load_yaml

        if profile not in PROFILES:
            raise KeyError(f"unknown training profile {profile!r}; expected one of {sorted(PROFILES)}")
        data = dict(load_yaml(PROFILES[profile]))
        data["profile"] = profile
        if config_yaml:
            data.update(load_yaml(config_yaml))
        data.update({k: v for k, v in overrides.items() if v is not None})
        return cls.from_dict(data, source=config_yaml or PROFILES[profile])

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class TrainResult:
    """What a run produced."""

    checkpoint: Path
    history: list[dict[str, float]]
    metrics: dict | None
    out_dir: Path


def set_seed(seed: int) -> None:
    """Seed python, numpy and torch."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _load_init(cfg: TrainConfig, spec: Any):
    """The checkpoint a fine-tuning run starts from (``cfg.init_checkpoint``), validated against the run."""
    from estimator.checkpoint import CheckpointError, load_checkpoint
    from estimator.weights import resolve_checkpoint

    name = cfg.init_checkpoint
    try:
        path = resolve_checkpoint(name)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"TrainConfig.init_checkpoint: {exc}") from None
    if spec.name != "fdn":
        raise ValueError(f"TrainConfig.init_checkpoint: fine-tuning is implemented for FDN, not model {cfg.model!r} "
                         "(a baseline's training preparation re-fits parts of it to the data)")
    try:
        ckpt = load_checkpoint(path)
    except CheckpointError as exc:
        raise ValueError(f"TrainConfig.init_checkpoint: {exc}") from None
    if ckpt.meta.get("model_class") != spec.class_name:
        raise ValueError(f"TrainConfig.init_checkpoint {name}: holds a {ckpt.meta.get('model_class')} model, this run "
                         f"trains {spec.class_name} (model {cfg.model!r})")
    if cfg.ablation != "full" or cfg.model_overrides:
        raise ValueError(f"TrainConfig.init_checkpoint {name}: the model config comes from the checkpoint; "
                         "ablation and model_overrides cannot change it")
    if (ckpt.config.seq_len, ckpt.config.pred_len) != (cfg.seq_len, cfg.pred_len):
        raise ValueError(f"TrainConfig.init_checkpoint {name}: checkpoint L/T ({ckpt.config.seq_len}, "
                         f"{ckpt.config.pred_len}) != this run's ({cfg.seq_len}, {cfg.pred_len})")
    return ckpt


def build_model_config(cfg: TrainConfig):
    """Model config from the YAML, the ablation (FDN) and the overrides; L/T checked against the TrainConfig."""
    from estimator.models.fdn_config import ABLATIONS, FDNConfig
    from estimator.models.registry import get_spec

    spec = get_spec(cfg.model)
    if spec.name != "fdn":
        if cfg.ablation != "full":
            raise ValueError(f"TrainConfig.ablation={cfg.ablation!r} applies to FDN only, not model {cfg.model!r}")
        path = spec.yaml if cfg.model_config == "estimator/fdn.yaml" else cfg.model_config
        model_cfg = spec.load_config(path, cfg.model_overrides)
        if (model_cfg.seq_len, model_cfg.pred_len) != (cfg.seq_len, cfg.pred_len):
            raise ValueError(f"model config L/T ({model_cfg.seq_len}, {model_cfg.pred_len}) != TrainConfig "
                             f"({cfg.seq_len}, {cfg.pred_len})")
        return model_cfg
    if cfg.ablation not in ABLATIONS:
        raise KeyError(f"TrainConfig.ablation={cfg.ablation!r} unknown; expected one of {sorted(ABLATIONS)}")
    base = FDNConfig.from_yaml(cfg.model_config).to_dict()
    model_cfg = FDNConfig.from_dict({**base, **ABLATIONS[cfg.ablation], **cfg.model_overrides},
                                    source=f"{cfg.model_config} + ablation {cfg.ablation!r} + model_overrides")
    if (model_cfg.seq_len, model_cfg.pred_len) != (cfg.seq_len, cfg.pred_len):
        raise ValueError(f"model config L/T ({model_cfg.seq_len}, {model_cfg.pred_len}) != TrainConfig "
                         f"({cfg.seq_len}, {cfg.pred_len})")
    return model_cfg


class _Scalars:
    """TensorBoard scalar writer that degrades to a no-op when tensorboard is unavailable."""

    def __init__(self, log_dir: Path, enabled: bool) -> None:
        self.writer = None
        self.note = ""
        if enabled:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.writer = SummaryWriter(str(log_dir))
            except ImportError:
                self.note = "tensorboard not installed: no TensorBoard scalars (pip install fdn-env[tensorboard])"

    def add(self, values: dict[str, float], step: int) -> None:
        if self.writer is not None:
            for k, v in values.items():
                self.writer.add_scalar(k, v, step)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def _load_split(cfg: TrainConfig, episodes: list[EpisodeArrays]):
    return split_episodes(episodes, test=cfg.test_episodes, train=cfg.train_episodes)


def train(cfg: TrainConfig, resume: str | os.PathLike[str] | None = None,
          episodes: list[EpisodeArrays] | None = None) -> TrainResult:
    """Run one training job (see module docstring). ``episodes`` skips loading ``cfg.data_dir`` (tests)."""
    from estimator.losses import FDNLoss
    from estimator.models.registry import build_model, get_spec

    spec = get_spec(cfg.model)
    is_fdn = spec.name == "fdn"

    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    say = print if cfg.progress else (lambda *a, **k: None)
    set_seed(cfg.seed)

    # 1-2. data, split, statistics (training episodes only)
    if episodes is None:
        from estimator.episodes import load_dataset

        t0 = time.perf_counter()
        episodes = prepare_dataset(load_dataset(cfg.data_dir))
        say(f"prepared {len(episodes)} episodes from {cfg.data_dir} in {time.perf_counter() - t0:.1f} s")
    split = _load_split(cfg, episodes)
    train_eps, test_eps = select(episodes, split.train), select(episodes, split.test)
    u_kind = common_u_kind(train_eps + test_eps, "fdn train")
    init = _load_init(cfg, spec) if cfg.init_checkpoint else None
    if init is not None:
        init_kind = checkpoint_u_kind(init.meta)
        if init_kind != u_kind:
            raise ValueError(f"fdn train --init {cfg.init_checkpoint}: the checkpoint was trained on u_kind "
                             f"{init_kind!r}, the data {cfg.data_dir} records {u_kind!r}")
    if init is not None:
        stats = init.norm_stats
        say(f"fine-tuning from {cfg.init_checkpoint} ({init.directory}): its weights, model config and "
            "normalisation statistics")
    else:
        stats = compute_norm_stats(train_eps, min_std=cfg.norm_min_std, q0_min_std=cfg.q0_min_std)
    say(f"split ({split.rule}): train {list(split.train)} | test {list(split.test)}")

    # 3. windows
    train_windows = WindowDataset(train_eps, stats, cfg.seq_len, cfg.pred_len, stride=cfg.window_stride)
    if len(train_windows) == 0:
        raise ValueError(
            f"no training windows: every training episode is shorter than L+T={cfg.seq_len + cfg.pred_len} samples"
        )
    drop_last = len(train_windows) >= cfg.batch_size
    loader = WindowLoader(train_windows, cfg.batch_size, shuffle=True, seed=cfg.seed, drop_last=drop_last,
                          decompose=is_fdn)  # only FDN's loss needs the per-window trend/residual targets
    steps_per_epoch = len(loader) if cfg.max_steps_per_epoch is None else min(len(loader), cfg.max_steps_per_epoch)
    total_steps = steps_per_epoch * cfg.epochs
    say(f"{len(train_windows)} training windows (stride {cfg.window_stride}), {steps_per_epoch} steps/epoch, "
        f"{cfg.epochs} epochs, batch {cfg.batch_size}")

    # 4. model, optimiser, schedule
    model_cfg = init.config if init is not None else build_model_config(cfg)
    model = build_model(spec.name, model_cfg, seed=cfg.seed)
    if init is not None:
        model.load_state_dict(init.model.state_dict())
    if is_fdn:
        loss_fn = FDNLoss(model_cfg)

        def objective(batch) -> tuple[torch.Tensor, dict[str, float]]:
            terms_t = loss_fn(model(batch.x, sample=False), batch.y_trend, batch.y_res)  # no residual sample needed
            return terms_t.total, {"trend_mse": float(terms_t.trend.detach()),
                                   "residual_nll": float(terms_t.residual.detach())}
    else:
        from estimator.models.baselines.base import absolute_position_stats

        model.set_input_stats(stats, *absolute_position_stats(train_eps))
        model.prepare_training(train_windows, cfg.seed)
        objective = model.training_loss
    device = torch.device(cfg.device)
    model.to(device)
    if device.type != "cpu":
        step_on_cpu = objective

        def objective(batch) -> tuple[torch.Tensor, dict[str, float]]:
            moved = {k: getattr(batch, k).to(device) for k in ("x", "y", "y_trend", "y_res", "y_now")
                     if getattr(batch, k) is not None}
            return step_on_cpu(dataclasses.replace(batch, **moved))
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=cfg.lr, fused=True)  # fused kernel: same update rule, faster on CPU
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=cfg.lr, total_steps=total_steps,
                                                    pct_start=cfg.pct_start)
    start_epoch, step, history = 0, 0, []
    if resume is not None:
        ckpt = load_checkpoint(resume)
        if ckpt.config.to_dict() != model_cfg.to_dict():
            diff = sorted(k for k, v in model_cfg.to_dict().items() if ckpt.config.to_dict().get(k) != v)
            raise ValueError(f"--resume {resume}: the checkpoint's model config differs in {diff}")
        model.load_state_dict(ckpt.model.state_dict())
        state = load_training_state(resume, model, optimizer, scheduler)
        start_epoch, step, history = int(state["epoch"]), int(state["step"]), list(state.get("history", []))
        if state.get("total_steps") != total_steps:
            raise ValueError(f"--resume {resume}: schedule had {state.get('total_steps')} steps, this run {total_steps}"
                             " (same data, profile and seed are needed)")
        say(f"resumed from {resume} at epoch {start_epoch}, step {step}")

    # 5. loop
    scalars = _Scalars(out_dir / "tb", cfg.tensorboard)
    if scalars.note:
        say(scalars.note)
    n_params = sum(p.numel() for p in model.parameters())
    ckpt_dir = out_dir / "checkpoints" / f"E{start_epoch}"
    start_step = step
    # torch's thread count decides the summation order, so the weights: every checkpoint names it (provenance)
    made_with = runtime()
    later = f" (time estimate after {ESTIMATE_AFTER_STEPS} steps)" if total_steps - step > ESTIMATE_AFTER_STEPS else ""
    say(f"{spec.label}: {n_params:,} parameters, {total_steps - step} steps of batch {cfg.batch_size} to run{later}")
    for epoch in range(start_epoch, cfg.epochs):
        model.train()
        loader.set_epoch(epoch)
        sums: dict[str, float] = {}
        seen = 0
        t_epoch = time.perf_counter()
        bar = None
        if cfg.progress:
            from tqdm import tqdm

            bar = tqdm(total=steps_per_epoch, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="step", leave=True)
        for i, batch in enumerate(loader):
            if i >= steps_per_epoch:
                break
            loss, parts = objective(batch)
            loss_value = float(loss.detach())
            if not math.isfinite(loss_value):
                raise FloatingPointError(f"training loss is {loss_value} at step {step + 1} (epoch {epoch + 1})")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = float(torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip, foreach=True))
            optimizer.step()
            scheduler.step()
            step += 1
            seen += len(batch)
            if step == start_step + ESTIMATE_AFTER_STEPS and cfg.progress:
                rate = seen / max(time.perf_counter() - t_epoch, 1e-9)
                left = (total_steps - step) * cfg.batch_size / rate
                say(f"measured {rate:.0f} samples/s: about {_duration(left)} of training left "
                    f"({total_steps - step} steps)")
            terms = {"loss": loss_value, **parts}
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + v
            if step % cfg.log_every == 0 or i == steps_per_epoch - 1:
                scalars.add({f"train/{k}": v for k, v in terms.items()}
                            | {"train/lr": scheduler.get_last_lr()[0], "train/grad_norm": grad_norm}, step)
                if bar is not None:
                    bar.set_postfix(loss=f"{terms['loss']:.4f}", lr=f"{scheduler.get_last_lr()[0]:.2e}")
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        n_steps = max(1, min(len(loader), steps_per_epoch))
        elapsed = time.perf_counter() - t_epoch
        record = {"epoch": epoch + 1, "step": step, "seconds": elapsed, "samples_per_s": seen / max(elapsed, 1e-9),
                  **{k: v / n_steps for k, v in sums.items()}}
        history.append(record)
        scalars.add({f"epoch/{k}": v for k, v in record.items() if k not in ("epoch", "step")}, step)
        say(f"epoch {epoch + 1}: loss {record['loss']:.4f}, {record['samples_per_s']:.0f} samples/s, {elapsed:.0f} s")
        train_state = {"epoch": epoch + 1, "step": step, "total_steps": total_steps, "history": history,
                       "seed": cfg.seed, "split": split.to_dict(), "train_config": cfg.to_dict(), "u_kind": u_kind,
                       "n_train_windows": len(train_windows), "runtime": made_with}
        if init is not None:
            train_state["init"] = {"checkpoint": str(cfg.init_checkpoint), "directory": str(init.directory),
                                   "weights_sha256": init.meta.get("files", {}).get("model.safetensors", {})
                                   .get("sha256")}
        ckpt_dir = out_dir / "checkpoints" / f"E{epoch + 1}"
        save_checkpoint(ckpt_dir, model, model_cfg, stats, train_state,
                        optimizer if cfg.save_optimizer else None, scheduler if cfg.save_optimizer else None,
                        model_class=spec.class_name)
    scalars.close()
    model.to("cpu")
    say(f"checkpoint: {ckpt_dir} ({n_params:,} parameters)")

    # 6. test metrics
    metrics = None
    if cfg.evaluate and test_eps:
        from estimator.evaluate import evaluate_forecaster, plot_reconstruction
        from estimator.forecaster import Forecaster

        forecaster = Forecaster(model.eval(), model_cfg, stats)
        t_eval = time.perf_counter()
        result = evaluate_forecaster(forecaster, test_eps, cfg.eval_delays_ms, cfg.eval_batch_size, cfg.progress,
                                     segment_s=cfg.eval_segment_s, all_horizons=cfg.eval_all_horizons)
        scope = ("every window of the test episodes" if cfg.eval_segment_s is None else
                 f"the centred {cfg.eval_segment_s:g} s of each test episode (eval_segment_s; full: fdn evaluate)")
        metrics = {"checkpoint": str(ckpt_dir), "ablation": cfg.ablation, "eval_seconds": time.perf_counter() - t_eval,
                   "eval_scope": scope, **result.to_dict()}
        (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
        say(f"test metrics on {scope}:")
        say(result.summary())
        if cfg.figure:
            rec = result.reconstructions[0]
            k = rec.index_of(int(round(cfg.eval_delays_ms[0] * model_cfg.fs_hz / 1000.0)))
            fig = plot_reconstruction(rec, out_dir / "reconstruction.png", k=k, fs_hz=model_cfg.fs_hz)
            say(f"figure: {fig}")
    return TrainResult(ckpt_dir, history, metrics, out_dir)
