"""The paper's comparative study (Sec. IV-C-E) on a dataset of episode records: ``fdn benchmark``.

For every run of a profile (FDN, the ten baselines, the seven Table V ablations, over seeds) the one trainer
(:func:`estimator.train.train`) trains the model, or a finished checkpoint in the results directory is loaded, and
the test episodes are reconstructed in full (every stride-1 window, nothing dropped) and scored with
:mod:`estimator.metrics` - the project's only metric implementation:

* Tables II-IV: HF wRMSE, LF pRMSE and CRPS at t_delay = 100 ms and 1,000 ms, in N and Nm;
* Table V: the ablations on the normalised scale over all horizon steps, relative to FDN;
* per-horizon error curves; PIT histograms and 50 %/90 % coverage of the probabilistic models;
* parameter count, batch-1 latency (1 thread) and training samples/s of every model;
* a Fig.-6-like figure (f_x and m_y with mu +- 3 sigma; the trend is dashed under the mean, so both stay visible);
* a check of the paper's findings, stated as measured.

Resumable: each (run, seed) writes ``runs/<run>/seed<k>/result.json`` atomically when it is complete and is skipped
when that file exists; a run killed during training resumes from its last epoch checkpoint. ``benchmark.json``
records the resolved profile, its hash, the data fingerprint and the code version; a results directory is never
mixed with another configuration. A log goes to ``benchmark.log``.

Profiles (``configs/estimator/benchmark_<name>.yaml``): ``quick``, ``standard``, ``budget`` (does the comparison
depend on the training budget?), ``paper``; before it starts the
benchmark prints a time estimate from training and inference throughput measured on this machine.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import hashlib
import json
import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from estimator.data import EpisodeArrays, NormStats, WindowDataset, compute_norm_stats
from estimator.evaluate import EpisodeReconstruction, all_horizon_metrics, centre_segment, reconstruct
from estimator.forecaster import Forecaster
from estimator.metrics import EpisodePrediction, evaluate_reconstructions
from estimator.provenance import code_version, runtime

__all__ = [
    "PROFILES",
    "BenchmarkProfile",
    "RunSpec",
    "load_profile",
    "plan_runs",
    "calibrate",
    "estimate_seconds",
    "run_benchmark",
    "write_report",
]

log = logging.getLogger("estimator.benchmark")

PROFILES = {name: f"estimator/benchmark_{name}.yaml" for name in ("quick", "standard", "budget", "paper")}
RESULT_FILE = "result.json"
#: Table V rows in the paper's order (FDN's ablation names, estimator.models.fdn_config.ABLATIONS)
ABLATION_ORDER = ("wo_fef", "wo_fef_w", "wo_fef_moe", "wo_fpf", "wo_modspec", "wo_trdhead", "wo_reshead")
ABLATION_LABELS = {"wo_fef": "w/o FEF", "wo_fef_w": "w/o FEF-W", "wo_fef_moe": "w/o FEF-MoE", "wo_fpf": "w/o FPF",
                   "wo_modspec": "w/o ModSpec", "wo_trdhead": "w/o TrdHead", "wo_reshead": "w/o ResHead"}


# ----------------------------------------------------------------------------------------------------------------
# Profile and runs
# ----------------------------------------------------------------------------------------------------------------


@dataclass
class BenchmarkProfile:
    """What to train and how to score it (one YAML file; every field documented in the shipped profiles)."""

    name: str = "custom"
    """profile name (informational)."""
    description: str = ""
    """one line shown in the report."""
    models: list[str] = field(default_factory=lambda: ["fdn"])
    """registry names of the main-table models (``estimator.models.registry``); the constant predictor is always
    added."""
    ablations: list[str] = field(default_factory=list)
    """FDN Table V ablations (``wo_fef`` ...); FDN itself is their reference."""
    seeds: list[int] = field(default_factory=lambda: [0])
    """seeds of every run."""
    extra_seeds: list[int] = field(default_factory=list)
    """further seeds for FDN and the ``best_baselines`` best baselines (chosen after the first seeds)."""
    best_baselines: int = 0
    """how many baselines get ``extra_seeds`` (ranked by their mean normalised error at 100 ms)."""
    train: dict[str, Any] = field(default_factory=dict)
    """``TrainConfig`` overrides of every run (epochs, window_stride, max_steps_per_epoch, lr, batch_size, ...)."""
    authors_lr: bool = False
    """True: each model's learning rate from its YAML ``train`` section (the authors'), else ``train.lr``."""
    model_train: dict[str, dict[str, Any]] = field(default_factory=dict)
    """per-model ``TrainConfig`` overrides (e.g. fewer steps for GPR)."""
    model_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    """per-model config field overrides (tests use tiny models)."""
    delays_ms: list[int] = field(default_factory=lambda: [100, 1000])
    """t_delay of Tables II-IV."""
    segment_s: float | None = None
    """None = whole test episodes (the paper); a number scores each test episode's centred segment (tests only)."""
    curve_horizons: list[int] = field(default_factory=lambda: [1, *range(5, 101, 5)])
    """horizon steps of the per-horizon error curves."""
    ablation_all_horizons: bool = True
    """score FDN and its ablations over all horizon steps (Table V protocol)."""
    ablation_segment_s: float | None = None
    """None = Table V on the whole test episodes; a number = on the centred segment of that many seconds of windows
    of each test episode (CPU budget: the ablations are scored only for Table V; FDN's Tables II-IV stay whole)."""
    latency_reps: int = 200
    """timed batch-1 forward passes per model (after 10 warm-up passes, 1 thread)."""
    eval_batch_size: int = 512
    """windows per forward pass when scoring."""
    figure_seconds: float = 8.0
    """length of the excerpt of each test episode in the Fig.-6-like figure."""

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "benchmark profile") -> BenchmarkProfile:
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise KeyError(f"{source}: unknown benchmark profile key(s) {unknown}; valid keys: {sorted(known)}")
        prof = cls(**data)
        prof.validate(source)
        return prof

    def validate(self, source: str) -> None:
        from estimator.models.fdn_config import ABLATIONS
        from estimator.models.registry import MODEL_SPECS

        bad = [m for m in self.models if m not in MODEL_SPECS]
        if bad:
            raise KeyError(f"{source}: models {bad} are not in the registry {sorted(MODEL_SPECS)}")
        bad = [a for a in self.ablations if a not in ABLATIONS or a == "full"]
        if bad:
            raise KeyError(f"{source}: ablations {bad} unknown; expected some of {list(ABLATION_ORDER)}")
        if self.ablations and "fdn" not in self.models:
            raise ValueError(f"{source}: ablations need 'fdn' in models (it is their reference)")
        if not self.seeds:
            raise ValueError(f"{source}: seeds must not be empty")
        for t in self.delays_ms:
            if t <= 0:
                raise ValueError(f"{source}: delays_ms must be positive, got {t}")

    def to_dict(self) -> dict[str, Any]:
        return {k: copy.deepcopy(getattr(self, k)) for k in self.__dataclass_fields__}


def load_profile(profile: str) -> BenchmarkProfile:
    """A shipped profile by name (quick, standard, paper) or a YAML path."""
    from configs import load_yaml

    if profile in PROFILES:
        data, source = load_yaml(PROFILES[profile]), PROFILES[profile]
    else:
        path = Path(profile)
        if not path.is_file():
            raise FileNotFoundError(f"benchmark profile {profile!r}: not a shipped profile {sorted(PROFILES)} "
                                    "and not a YAML file")
        data, source = load_yaml(path), str(path)
    data = dict(data)
    data.setdefault("name", profile if profile in PROFILES else Path(profile).stem)
    return BenchmarkProfile.from_dict(data, source)


@dataclass(frozen=True)
class RunSpec:
    """One trained model configuration: registry ``model`` (+ FDN ``ablation``), scored over ``seeds``."""

    run_id: str
    model: str
    ablation: str = "full"
    label: str = ""
    table: str = "main"  # "main" (Tables II-IV) or "ablation" (Table V only)


def plan_runs(profile: BenchmarkProfile) -> list[RunSpec]:
    """Runs of the main tables (profile order) then the ablations (paper order)."""
    from estimator.models.registry import get_spec

    runs = [RunSpec(m, m, "full", get_spec(m).label, "main") for m in profile.models]
    for a in ABLATION_ORDER:
        if a in profile.ablations:
            runs.append(RunSpec(f"fdn-{a}", "fdn", a, ABLATION_LABELS[a], "ablation"))
    return runs


def train_config_for(profile: BenchmarkProfile, run: RunSpec, seed: int, out_dir: Path, data_dir: str):
    """The :class:`~estimator.train.TrainConfig` of one (run, seed)."""
    from estimator.models.registry import get_spec
    from estimator.train import TrainConfig

    values: dict[str, Any] = {"profile": f"benchmark-{profile.name}"}
    values.update(profile.train)
    if profile.authors_lr:
        values.update({k: v for k, v in get_spec(run.model).authors_train().items() if k == "lr"})
    values.update(profile.model_train.get(run.model, {}))
    values.update(dict(model=run.model, ablation=run.ablation, seed=int(seed), out_dir=str(out_dir),
                       data_dir=data_dir, evaluate=False, figure=False, tensorboard=False,
                       model_overrides=dict(profile.model_overrides.get(run.model, {}))))
    values.setdefault("model_config", get_spec(run.model).yaml)
    return TrainConfig.from_dict(values, source=f"profile {profile.name} run {run.run_id}")


# ----------------------------------------------------------------------------------------------------------------
# Small utilities
# ----------------------------------------------------------------------------------------------------------------


def _atomic_write(path: Path, text: str) -> None:
    from estimator.episodes import atomic_write_text

    atomic_write_text(path, text)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def _sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def data_fingerprint(data_dir: str | os.PathLike[str]) -> str:
    """SHA-256 of the dataset's content: each episode's name and file bytes, in the manifest's order.

    Not of ``manifest.json`` itself, whose wall times, worker count and code hashes change when the same episodes
    are simulated again: a dataset regenerated bit for bit (the simulator is deterministic) keeps its fingerprint, so
    a benchmark started on it resumes in a later session. ``"no-manifest"`` without a manifest.
    """
    root = Path(data_dir)
    manifest = root / "manifest.json"
    if not manifest.is_file():
        return "no-manifest"
    try:
        episodes = json.loads(manifest.read_text(encoding="utf-8"))["episodes"]
        files = [(str(e["name"]), str(e["file"])) for e in episodes]
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{manifest}: not a dataset manifest (needs an 'episodes' list with 'name' and 'file'): "
                         f"{exc}") from None
    digest = hashlib.sha256()
    for name, file in files:
        digest.update(name.encode("utf-8") + b"\0")
        path = root / file
        if not path.is_file():
            raise FileNotFoundError(f"{manifest}: episode {name!r} names {file}, which is missing")
        with path.open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def count_parameters(model: torch.nn.Module) -> int:
    """Parameter count as the authors report it (GPR: lower triangle of the Cholesky factor)."""
    counter = getattr(model, "parameter_count", None)
    return int(counter()) if callable(counter) else int(sum(p.numel() for p in model.parameters()))


def batch1_latency_ms(forecaster: Forecaster, reps: int, warmup: int = 10) -> dict[str, float]:
    """Mean and std (ms) of ``reps`` batch-1 forward passes on one thread (paper Table 8 protocol, fewer reps)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        x = torch.zeros(1, forecaster.seq_len, forecaster.n_inputs)
        for _ in range(warmup):
            forecaster.forecast_normalized(x)
        times = []
        for _ in range(max(1, reps)):
            t0 = time.perf_counter()
            forecaster.forecast_normalized(x)
            times.append((time.perf_counter() - t0) * 1000.0)
    finally:
        torch.set_num_threads(threads)
    return {"mean_ms": float(np.mean(times)), "std_ms": float(np.std(times, ddof=1)) if len(times) > 1 else 0.0,
            "reps": len(times)}


# ----------------------------------------------------------------------------------------------------------------
# Calibration and time estimate
# ----------------------------------------------------------------------------------------------------------------


def calibrate(models: Sequence[str], windows: WindowDataset, profile: BenchmarkProfile, min_seconds: float = 1.0,
              max_steps: int = 30, device: str = "cpu") -> dict[str, dict[str, float]]:
    """Measured training samples/s (batch from the profile, real windows) and inference windows/s per model.

    A few optimisation steps per model (2 warm-up, then until ``min_seconds`` or ``max_steps``) and two
    inference batches; the models are built like the benchmark's runs and thrown away.
    """
    from estimator.losses import FDNLoss
    from estimator.models.baselines.base import absolute_position_stats
    from estimator.models.registry import build_model, get_spec

    batch_size = int(profile.train.get("batch_size", 64))
    out: dict[str, dict[str, float]] = {}
    rng = np.random.default_rng(0)
    for name in models:
        spec = get_spec(name)
        overrides = dict(profile.model_overrides.get(name, {}))
        cfg = spec.load_config(None, overrides)
        model = build_model(name, cfg, seed=0)
        if name == "fdn":
            loss_fn = FDNLoss(cfg)

            def objective(b, m=model, lf=loss_fn):  # noqa: ANN001, ANN202
                return lf(m(b.x, sample=False), b.y_trend, b.y_res).total, {}
        else:
            model.set_input_stats(windows.stats, *absolute_position_stats(windows.episodes))
            model.prepare_training(windows, 0)
            objective = model.training_loss
        dev = torch.device(device)
        model.to(dev)
        opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-5)
        model.train()
        steps, t_start = 0, None
        while True:
            if steps == 2:
                t_start = time.perf_counter()
            idx = rng.integers(0, len(windows), batch_size)
            batch = windows.batch(idx, decompose=name == "fdn")
            if dev.type != "cpu":
                batch = dataclasses.replace(batch, **{k: getattr(batch, k).to(dev) for k in
                                                      ("x", "y", "y_trend", "y_res", "y_now")
                                                      if getattr(batch, k) is not None})
            loss, _ = objective(batch)
            if dev.type == "cuda":
                torch.cuda.synchronize(dev)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            steps += 1
            if t_start is not None and (time.perf_counter() - t_start >= min_seconds or steps - 2 >= max_steps):
                break
        train_rate = (steps - 2) * batch_size / (time.perf_counter() - t_start)
        model.to("cpu")
        model.eval()
        fc = Forecaster(model, cfg, windows.stats)
        n_eval = min(len(windows), profile.eval_batch_size)
        xb = windows.batch(np.arange(n_eval), decompose=False).x
        fc.forecast_normalized(xb[: min(8, n_eval)])
        t0 = time.perf_counter()
        fc.forecast_normalized(xb)
        eval_rate = n_eval / max(time.perf_counter() - t0, 1e-9)
        latency = batch1_latency_ms(fc, reps=5, warmup=2)["mean_ms"]
        out[name] = {"train_samples_per_s": float(train_rate), "eval_windows_per_s": float(eval_rate),
                     "latency_ms": float(latency), "params": count_parameters(model)}
        log.info("calibration %-18s train %8.0f samples/s, inference %8.0f windows/s", name, train_rate, eval_rate)
    return out


def _train_samples(cfg, n_windows: int) -> int:  # noqa: ANN001 - TrainConfig
    """Samples one training run processes (the trainer drops the last partial batch)."""
    steps_per_epoch = max(1, n_windows // cfg.batch_size) if n_windows >= cfg.batch_size else 1
    if cfg.max_steps_per_epoch is not None:
        steps_per_epoch = min(steps_per_epoch, cfg.max_steps_per_epoch)
    return steps_per_epoch * cfg.epochs * cfg.batch_size


#: fixed overhead of one (run, seed) in s (model build, checkpoint writes and reads)
RUN_OVERHEAD_S = 5.0
#: metric cost per scored (window, horizon) pair in s (estimator.metrics on this machine: ~0.2 s per 150k windows)
METRIC_S_PER_WINDOW = 1.5e-6


def estimate_seconds(profile: BenchmarkProfile, runs: Sequence[RunSpec], calibration: dict[str, dict[str, float]],
                     n_train_windows_by_stride: Callable[[int], int], n_test_windows: int,
                     data_dir: str = "", n_table5_windows: int | None = None,
                     ) -> tuple[float, list[tuple[str, int, float]]]:
    """Estimated wall time of the whole profile and per (run, seed) rows ``(run_id, seed, seconds)``.

    Training time = trained samples / measured samples/s; scoring time = scored windows / measured windows/s
    (the CNN's exact sliding evaluation: / 50) + metric and fixed overheads + the latency loop; the extra seeds
    are counted for FDN and the ``best_baselines`` slowest candidates (an upper bound: the best ones are known only
    after the first seeds).
    """
    rows = []
    n5 = n_test_windows if n_table5_windows is None else n_table5_windows
    n_curves = len(profile.curve_horizons) + len(profile.delays_ms)

    def one(run: RunSpec, seed: int) -> float:
        cfg = train_config_for(profile, run, seed, Path("."), data_dir)
        cal = calibration[run.model]
        train_s = _train_samples(cfg, n_train_windows_by_stride(cfg.window_stride)) / cal["train_samples_per_s"]
        rate = cal["eval_windows_per_s"] * (50.0 if run.model == "cnn" else 1.0)
        table5 = profile.ablation_all_horizons and run.model == "fdn" and (run.table == "ablation"
                                                                          or bool(profile.ablations))
        separate = table5 and profile.ablation_segment_s is not None
        eval_s = RUN_OVERHEAD_S
        if not (run.table == "ablation" and separate):
            eval_s += n_test_windows / rate + METRIC_S_PER_WINDOW * n_test_windows * n_curves
        if table5:
            eval_s += (n5 / rate if separate else 0.0) + METRIC_S_PER_WINDOW * n5 * 100
        eval_s += (profile.latency_reps + 10) * cal.get("latency_ms", 10.0) / 1e3
        return train_s + eval_s

    for run in runs:
        for seed in profile.seeds:
            rows.append((run.run_id, seed, one(run, seed)))
    if profile.extra_seeds:
        main = [r for r in runs if r.table == "main"]
        fdn = [r for r in main if r.model == "fdn"]
        base = sorted((r for r in main if r.model != "fdn"), key=lambda r: -one(r, profile.seeds[0]))
        for run in fdn + base[: profile.best_baselines]:
            for seed in profile.extra_seeds:
                rows.append((run.run_id, seed, one(run, seed)))
    return float(sum(r[2] for r in rows)), rows


# ----------------------------------------------------------------------------------------------------------------
# Scoring one model
# ----------------------------------------------------------------------------------------------------------------


def _report_dict(report) -> dict[str, Any]:  # noqa: ANN001 - MetricReport
    out = report.to_dict()
    out.pop("per_channel", None)
    return out


def sliding_reconstruct(forecaster: Forecaster, episodes: Sequence[EpisodeArrays],
                        delays_steps: Sequence[int]) -> list[EpisodeReconstruction]:
    """:func:`estimator.evaluate.reconstruct` for a deterministic point estimator with ``sliding_estimates`` (the
    CNN): one pass per episode instead of one forward per window; same windows, same rows, same values."""
    stats = forecaster.norm_stats
    L, T = forecaster.seq_len, forecaster.pred_len
    delays = tuple(int(d) for d in delays_steps)
    out = []
    for ep in episodes:
        n_win = ep.n_samples - L - T + 1
        if n_win < 1:
            continue
        x_norm = torch.as_tensor(stats.normalize_inputs(np.asarray(ep.x, dtype=np.float64)), dtype=torch.float32)
        est = forecaster.model.sliding_estimates(x_norm)[:n_win].numpy().astype(np.float64)
        est = (est * stats.std_o + stats.mean_o).astype(np.float32)  # (n_win, 6) physical
        index = np.stack([np.arange(n_win) + L - 1 + d for d in delays])  # (D, M)
        mean = np.broadcast_to(est, (len(delays), *est.shape)).copy()
        out.append(EpisodeReconstruction(ep.name, delays, index, np.asarray(ep.wrench, np.float32)[index], mean,
                                         None, mean.copy()))
    return out


def _reconstruct(forecaster: Forecaster, episodes: Sequence[EpisodeArrays], delays: Sequence[int],
                 batch_size: int) -> list[EpisodeReconstruction]:
    if hasattr(forecaster.model, "sliding_estimates") and not forecaster.probabilistic:
        return sliding_reconstruct(forecaster, episodes, delays)
    return reconstruct(forecaster, episodes, delays, batch_size=batch_size)


def score_all_horizons(forecaster: Forecaster, episodes: Sequence[EpisodeArrays],
                       profile: BenchmarkProfile) -> dict[str, Any]:
    """Table V metrics: every horizon step 1..T pooled (normalised scale) on ``episodes``."""
    recs = _reconstruct(forecaster, episodes, range(1, forecaster.pred_len + 1), profile.eval_batch_size)
    out = all_horizon_metrics(recs, forecaster.norm_stats, forecaster.fs_hz)
    out["episodes"] = [r.name for r in recs]
    return out


def score(forecaster: Forecaster, episodes: Sequence[EpisodeArrays], profile: BenchmarkProfile,
          all_horizons: bool, deterministic_too: bool = False, figure_episodes: Sequence[str] = ()) -> dict[str, Any]:
    """Metrics of one forecaster on whole test episodes (see the module docstring).

    Returns ``{"scored": {"delays": {ms: report}, "curves": {...}}, "all_horizons": ... | None, "figure": {...}}``
    and, when ``deterministic_too``, the same figures scored by the mean only under ``"scored_mean_only"``.
    """
    fs = forecaster.fs_hz
    main_steps = [int(round(ms * fs / 1000.0)) for ms in profile.delays_ms]
    wanted = set(main_steps) | {h for h in profile.curve_horizons if 1 <= h <= forecaster.pred_len}
    if all_horizons:
        wanted |= set(range(1, forecaster.pred_len + 1))
    recs = _reconstruct(forecaster, episodes, sorted(wanted), profile.eval_batch_size)
    n_windows = sum(r.time_index.shape[1] for r in recs)
    expected = sum(max(0, e.n_samples - forecaster.seq_len - forecaster.pred_len + 1) for e in episodes)
    if n_windows != expected:  # the evaluator must score every window of every test episode
        raise RuntimeError(f"benchmark: scored {n_windows} windows, the test episodes have {expected}")
    norm = {"mean_o": forecaster.norm_stats.mean_o, "std_o": forecaster.norm_stats.std_o}

    def preds(k: int, with_std: bool) -> list[EpisodePrediction]:
        out = []
        for r in recs:
            p = r.prediction(k)
            out.append(p if with_std else EpisodePrediction(p.label, p.mean, None, p.name, p.time_index))
        return out

    variants = [("scored", forecaster.probabilistic)]
    if deterministic_too and forecaster.probabilistic:
        variants.append(("scored_mean_only", False))
    result: dict[str, Any] = {"n_windows": n_windows, "episodes": [r.name for r in recs]}
    for key, with_std in variants:
        delays = {}
        for ms, d in zip(profile.delays_ms, main_steps, strict=True):
            delays[str(ms)] = _report_dict(evaluate_reconstructions(preds(recs[0].index_of(d), with_std), norm,
                                                                    fs_hz=fs))
        curves: dict[str, list[float]] = {"horizon": [], "wrmse_norm": [], "prmse_norm": [], "crps_norm": []}
        for h in sorted(h for h in profile.curve_horizons if 1 <= h <= forecaster.pred_len):
            rep = evaluate_reconstructions(preds(recs[0].index_of(h), with_std), norm, fs_hz=fs, keep_pit=False)
            curves["horizon"].append(h)
            for name in ("wrmse_norm", "prmse_norm", "crps_norm"):
                curves[name].append(float(getattr(rep, name)["All"]))
        result[key] = {"delays": delays, "curves": curves}
    if all_horizons:
        result["all_horizons"] = all_horizon_metrics(recs, forecaster.norm_stats, fs)
        result["all_horizons"]["episodes"] = [r.name for r in recs]
    else:
        result["all_horizons"] = None
    # figure data: an excerpt of selected episodes at the first delay (fx and my)
    k = recs[0].index_of(main_steps[0])
    fig: dict[str, Any] = {}
    n_keep = int(profile.figure_seconds * fs)
    for r in recs:
        if r.name not in figure_episodes:
            continue
        idx = r.time_index[k]
        centre = len(idx) // 2
        sl = slice(max(0, centre - n_keep // 2), max(0, centre - n_keep // 2) + n_keep)
        fig[r.name] = {"t": (idx[sl] / fs).tolist(), "label": r.label[k][sl][:, [0, 4]].tolist(),
                       "mean": r.mean[k][sl][:, [0, 4]].tolist(), "trend": r.trend[k][sl][:, [0, 4]].tolist(),
                       "std": None if r.std is None else r.std[k][sl][:, [0, 4]].tolist()}
    result["figure"] = fig
    return result


def score_constant(episodes: Sequence[EpisodeArrays], stats: NormStats, profile: BenchmarkProfile,
                   seq_len: int = 100, pred_len: int = 100, fs_hz: float = 100.0) -> dict[str, Any]:
    """The constant predictor (training mean and std of the wrench) on the same samples as the forecasters."""
    norm = {"mean_o": stats.mean_o, "std_o": stats.std_o}
    delays = {}
    curves: dict[str, list[float]] = {"horizon": [], "wrmse_norm": [], "prmse_norm": [], "crps_norm": []}
    steps = {int(round(ms * fs_hz / 1000.0)): str(ms) for ms in profile.delays_ms}
    for h in sorted(set(steps) | set(profile.curve_horizons)):
        preds = []
        for e in episodes:
            n_win = e.n_samples - seq_len - pred_len + 1
            if n_win < 1:
                continue
            index = np.arange(n_win) + seq_len - 1 + h
            label = np.asarray(e.wrench, dtype=np.float64)[index]
            preds.append(EpisodePrediction(label, np.broadcast_to(stats.mean_o.astype(np.float64), label.shape),
                                           np.broadcast_to(stats.std_o.astype(np.float64), label.shape), e.name,
                                           index))
        rep = evaluate_reconstructions(preds, norm, fs_hz=fs_hz, keep_pit=h in steps)
        if h in steps:
            delays[steps[h]] = _report_dict(rep)
        if h in profile.curve_horizons:
            curves["horizon"].append(h)
            for name in ("wrmse_norm", "prmse_norm", "crps_norm"):
                curves[name].append(float(getattr(rep, name)["All"]))
    return {"scored": {"delays": delays, "curves": curves}, "all_horizons": None, "figure": {}}


# ----------------------------------------------------------------------------------------------------------------
# The run loop
# ----------------------------------------------------------------------------------------------------------------


def _final_checkpoint(run_dir: Path, epochs: int) -> Path | None:
    path = run_dir / "checkpoints" / f"E{epochs}"
    return path if (path / "checkpoint.json").is_file() else None


def _last_checkpoint(run_dir: Path) -> Path | None:
    found = sorted((p for p in (run_dir / "checkpoints").glob("E*") if (p / "checkpoint.json").is_file()
                    and p.name[1:].isdigit()), key=lambda p: int(p.name[1:]))
    return found[-1] if found else None


def _rank_score(result: dict[str, Any], constant: dict[str, Any], ms: str) -> float:
    """Mean of the model's normalised wRMSE, pRMSE, CRPS at ``ms`` (All), each divided by the constant's."""
    rep, ref = result["scored"]["delays"][ms], constant["scored"]["delays"][ms]
    return float(np.mean([rep[f"{m}_norm"]["All"] / ref[f"{m}_norm"]["All"] for m in ("wrmse", "prmse", "crps")]))


@dataclass
class BenchmarkContext:
    """Data shared by every run of a benchmark."""

    data_dir: str
    out_dir: Path
    profile: BenchmarkProfile
    episodes: list[EpisodeArrays]
    train_names: tuple[str, ...]
    test_names: tuple[str, ...]
    stats: NormStats
    figure_episodes: tuple[str, ...]
    device: str = "cpu"

    def select(self, names: Sequence[str]) -> list[EpisodeArrays]:
        by = {e.name: e for e in self.episodes}
        return [by[n] for n in names]

    def table5_episodes(self) -> list[EpisodeArrays]:
        """Test episodes of Table V: whole, or their centred ``ablation_segment_s`` segments."""
        test = self.select(self.test_names)
        if self.profile.ablation_segment_s is None:
            return test
        n_win = max(1, int(round(self.profile.ablation_segment_s * 100)))
        return [centre_segment(e, n_win) for e in test]


def _figure_episodes(test: Sequence[EpisodeArrays]) -> tuple[str, ...]:
    """The longest soft test episode and the stiff test episode with the largest force (the paper's Soft-1 and
    Stiff-1); any other session: its longest."""
    picks = []
    by_session: dict[str, list[EpisodeArrays]] = {}
    for e in test:
        by_session.setdefault(e.session, []).append(e)
    for session, eps in by_session.items():
        key = (lambda e: e.max_abs_force) if session == "stiff" else (lambda e: e.n_samples)
        picks.append(max(eps, key=key).name)
    return tuple(picks[:2])


def run_one(ctx: BenchmarkContext, run: RunSpec, seed: int, progress: bool = True) -> dict[str, Any]:
    """Train (or load / resume) one (run, seed), score it and write its result file; returns the result."""
    from estimator.checkpoint import load_checkpoint
    from estimator.train import train

    run_dir = ctx.out_dir / "runs" / run.run_id / f"seed{seed}"
    result_path = run_dir / RESULT_FILE
    cfg = train_config_for(ctx.profile, run, seed, run_dir, ctx.data_dir)
    cfg.progress = progress
    cfg.device = ctx.device
    final = _final_checkpoint(run_dir, cfg.epochs)
    history: list[dict[str, float]] = []
    t0 = time.perf_counter()
    if final is None:
        resume = _last_checkpoint(run_dir)
        if resume is not None:
            log.info("%s seed %d: resuming training from %s", run.run_id, seed, resume)
        cfg.train_episodes, cfg.test_episodes = list(ctx.train_names), list(ctx.test_names)
        trained = train(cfg, resume=resume, episodes=ctx.episodes)
        final, history = trained.checkpoint, trained.history
        status = "trained"
    else:
        log.info("%s seed %d: loading the finished checkpoint %s", run.run_id, seed, final)
        status = "loaded"
    train_seconds = time.perf_counter() - t0
    ckpt = load_checkpoint(final)
    if not history:
        history = list(ckpt.train_state.get("history", []))
    split = ckpt.train_state.get("split", {})
    if split and tuple(split.get("test", ())) != ctx.test_names:
        raise RuntimeError(f"{final}: trained with test episodes {split.get('test')}, benchmark uses "
                           f"{list(ctx.test_names)}")
    forecaster = Forecaster(ckpt.model, ckpt.config, ckpt.norm_stats, ckpt.meta)
    t1 = time.perf_counter()
    prof = ctx.profile
    table5 = prof.ablation_all_horizons and run.model == "fdn" and (run.table == "ablation" or bool(prof.ablations))
    separate = table5 and prof.ablation_segment_s is not None
    if run.table == "ablation" and separate:  # ablations only enter Table V
        scores = {"all_horizons": score_all_horizons(forecaster, ctx.table5_episodes(), prof), "figure": {}}
    else:
        scores = score(forecaster, ctx.select(ctx.test_names), prof, all_horizons=table5 and not separate,
                       deterministic_too=run.model == "gpr", figure_episodes=ctx.figure_episodes)
        if separate:
            scores["all_horizons"] = score_all_horizons(forecaster, ctx.table5_episodes(), prof)
    rates = [h["samples_per_s"] for h in history if "samples_per_s" in h]
    result = {
        "run_id": run.run_id, "model": run.model, "ablation": run.ablation, "label": run.label, "table": run.table,
        "seed": seed, "status": status, "checkpoint": str(final.relative_to(ctx.out_dir)),
        "probabilistic": forecaster.probabilistic,
        "params": count_parameters(ckpt.model),
        "latency": batch1_latency_ms(forecaster, ctx.profile.latency_reps),
        "train_samples_per_s": float(np.mean(rates)) if rates else None,
        "train_steps": int(history[-1]["step"]) if history else None,
        "train_seconds": train_seconds if status == "trained" else None,
        "eval_seconds": time.perf_counter() - t1,
        **scores,
    }
    _atomic_write(result_path, json.dumps(result, default=_json_default))
    return result


def _setup_logging(out_dir: Path, progress: bool) -> logging.Handler:
    out_dir.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(out_dir / "benchmark.log", encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    if progress and not any(isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler)
                            for h in log.handlers):
        console = logging.StreamHandler()
        console.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(console)
    return handler


def prepare_context(data_dir: str, out_dir: Path, profile: BenchmarkProfile,
                    episodes: list[EpisodeArrays] | None = None) -> BenchmarkContext:
    """Load and prepare the dataset, split it by the paper's rule, compute the training statistics."""
    from estimator.data import select, split_episodes

    if episodes is None:
        from estimator.data import prepare_dataset
        from estimator.episodes import load_dataset

        episodes = prepare_dataset(load_dataset(data_dir))
    train_cfg = profile.train
    split = split_episodes(episodes, test=train_cfg.get("test_episodes"), train=train_cfg.get("train_episodes"))
    train_eps = select(episodes, split.train)
    stats = compute_norm_stats(train_eps, min_std=float(train_cfg.get("norm_min_std", 1e-6)),
                               q0_min_std=train_cfg.get("q0_min_std"))
    test_eps = select(episodes, split.test)
    if profile.segment_s is not None:
        n_win = max(1, int(round(profile.segment_s * 100)))
        segs = [centre_segment(e, n_win) for e in test_eps]
        episodes = [e for e in episodes if e.name not in split.test] + segs
        test_names = tuple(e.name for e in segs)
    else:
        test_names = tuple(split.test)
    ctx = BenchmarkContext(data_dir, out_dir, profile, episodes, tuple(split.train), test_names, stats, ())
    ctx.figure_episodes = _figure_episodes(ctx.select(test_names))
    return ctx


def _record_config(ctx: BenchmarkContext) -> dict[str, Any]:
    """Write (or check) ``benchmark.json``: profile, its hash, data fingerprint, split, code version and runtime
    (:mod:`estimator.provenance`)."""
    profile = ctx.profile.to_dict()
    config_hash = _sha256_text(json.dumps(profile, sort_keys=True, default=_json_default))[:16]
    record = {"profile": profile, "config_hash": config_hash, "data_dir": str(ctx.data_dir),
              "data_fingerprint": data_fingerprint(ctx.data_dir) if ctx.data_dir else "in-memory",
              "split": {"train": list(ctx.train_names), "test": list(ctx.test_names)},
              "code_version": code_version(), "torch_version": torch.__version__, "runtime": runtime()}
    path = ctx.out_dir / "benchmark.json"
    if path.is_file():
        old = json.loads(path.read_text(encoding="utf-8"))
        for key in ("config_hash", "data_fingerprint"):
            if old.get(key) != record[key]:
                raise RuntimeError(f"{path}: this results directory holds a benchmark with another {key} "
                                   f"({old.get(key)} != {record[key]}); use another --out to start a new one")
        record["started"] = old.get("started")
        record["resumed"] = [*old.get("resumed", []), time.strftime("%Y-%m-%d %H:%M:%S")]
        record["code_version_at_start"] = old.get("code_version_at_start", old.get("code_version"))
    else:
        record["started"] = time.strftime("%Y-%m-%d %H:%M:%S")
    _atomic_write(path, json.dumps(record, indent=1, default=_json_default))
    return record


def run_benchmark(data_dir: str, out_dir: str | os.PathLike[str], profile: BenchmarkProfile | str = "quick",
                  progress: bool = True, estimate_only: bool = False,
                  episodes: list[EpisodeArrays] | None = None,
                  on_run_done: Callable[[RunSpec, int], None] | None = None, device: str = "cpu") -> dict[str, Any]:
    """Run (or resume) a benchmark and write its report; see the module docstring.

    Args:
        data_dir: dataset directory (episode records + manifest).
        out_dir: results directory (created; resumed when it holds the same configuration).
        profile: a :class:`BenchmarkProfile`, a shipped name or a YAML path.
        progress: progress bars and console log lines.
        estimate_only: print the time estimate and stop.
        episodes: prepared episodes instead of loading ``data_dir`` (tests).
        on_run_done: called after every completed (run, seed) (tests use it to interrupt a benchmark).
        device: torch device of the training steps ('cuda' for GPU users); scoring runs on the CPU.

    Returns:
        ``{"estimate_s": ..., "report": path or None, "results": [...]}``.
    """
    prof = load_profile(profile) if isinstance(profile, str) else profile
    out = Path(out_dir)
    handler = _setup_logging(out, progress)
    try:
        t_start = time.perf_counter()
        ctx = prepare_context(data_dir, out, prof, episodes)
        ctx.device = device
        record = _record_config(ctx)
        log.info("benchmark %s (config %s, code %s): train %s | test %s", prof.name, record["config_hash"],
                 record["code_version"].get("git_describe", record["code_version"]["package_version"]),
                 list(ctx.train_names), list(ctx.test_names))
        runs = plan_runs(prof)
        # time estimate from throughput measured here (cached in calibration.json for resumed runs)
        cal_path = out / f"calibration_{device.replace(':', '-')}_{torch.get_num_threads()}threads.json"
        cal = json.loads(cal_path.read_text()) if cal_path.is_file() else {}
        missing = sorted({r.model for r in runs} - set(cal))
        train_eps = ctx.select(ctx.train_names)
        if missing:
            stride = int(prof.train.get("window_stride", 1))
            probe = WindowDataset(train_eps, ctx.stats, 100, 100, stride=max(stride, 1))
            cal.update(calibrate(missing, probe, prof, device=device))
            _atomic_write(cal_path, json.dumps(cal, indent=1))
        n_total = [max(0, e.n_samples - 199) for e in train_eps]

        def n_windows(stride: int) -> int:
            return int(sum(-(-n // stride) for n in n_total))

        n_test = sum(max(0, e.n_samples - 199) for e in ctx.select(ctx.test_names))
        n5 = sum(max(0, e.n_samples - 199) for e in ctx.table5_episodes())
        total_s, rows = estimate_seconds(prof, runs, cal, n_windows, n_test, data_dir, n5)
        done = {(r.run_id, s) for r in runs for s in [*prof.seeds, *prof.extra_seeds]
                if (out / "runs" / r.run_id / f"seed{s}" / RESULT_FILE).is_file()}
        left_s = sum(sec for rid, s, sec in rows if (rid, s) not in done)
        lines = [f"estimated time of profile {prof.name!r} on this machine: {_duration(total_s)} in total, "
                 f"{_duration(left_s)} left ({len(done)} of {len(rows)} (run, seed) entries done); "
                 f"{n_test} test windows"]
        load, cores = os.getloadavg()[0], os.cpu_count() or 1
        lines.append(f"  (throughput measured now with {torch.get_num_threads()} torch thread(s), load average "
                     f"{load:.1f} on {cores} cores" + ("; the machine is busy: the estimate and the run are slower "
                                                       "than on an idle machine - fewer threads help when it is "
                                                       "shared)" if load > cores + 0.5 else ")"))
        for rid, s, sec in rows:
            mark = "done" if (rid, s) in done else _duration(sec)
            lines.append(f"  {rid:<20} seed {s}: {mark}")
        for line in lines:
            log.info(line)
        _atomic_write(out / "estimate.txt", "\n".join(lines) + "\n")
        if estimate_only:
            return {"estimate_s": total_s, "report": None, "results": []}

        const_path = out / "constant" / RESULT_FILE
        if not const_path.is_file():
            _atomic_write(const_path, json.dumps(score_constant(ctx.select(ctx.test_names), ctx.stats, prof),
                                                 default=_json_default))
        constant = json.loads(const_path.read_text())
        jobs = [(r, s) for r in runs for s in prof.seeds]
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(rows), desc="benchmark", unit="run", initial=len(done))
        results = []

        def do(run: RunSpec, seed: int) -> None:
            path = out / "runs" / run.run_id / f"seed{seed}" / RESULT_FILE
            if path.is_file():
                log.info("%s seed %d: result present, skipped", run.run_id, seed)
                results.append(json.loads(path.read_text()))
                return
            log.info("%s seed %d: start", run.run_id, seed)
            res = run_one(ctx, run, seed, progress=progress)
            log.info("%s seed %d: done (%s, train %s, scoring %s)", run.run_id, seed, res["status"],
                     _duration(res["train_seconds"] or 0.0), _duration(res["eval_seconds"]))
            results.append(res)
            if bar is not None:
                bar.update(1)
            if on_run_done is not None:
                on_run_done(run, seed)

        for run, seed in jobs:
            do(run, seed)
        if prof.extra_seeds:
            firsts = {r["run_id"]: r for r in results if r["seed"] == prof.seeds[0] and r["table"] == "main"}
            ms = str(prof.delays_ms[0])
            ranked = sorted((rid for rid, r in firsts.items() if r["model"] != "fdn"),
                            key=lambda rid: _rank_score(firsts[rid], constant, ms))
            chosen = ranked[: prof.best_baselines]
            log.info("extra seeds %s for FDN and the best baselines %s", prof.extra_seeds, chosen)
            for run in runs:
                if run.table == "main" and (run.model == "fdn" or run.run_id in chosen):
                    for seed in prof.extra_seeds:
                        do(run, seed)
        if bar is not None:
            bar.close()
        report = write_report(out)
        log.info("report: %s (%s)", report, _duration(time.perf_counter() - t_start))
        return {"estimate_s": total_s, "report": report, "results": results}
    finally:
        log.removeHandler(handler)
        handler.close()


# ----------------------------------------------------------------------------------------------------------------
# Report
# ----------------------------------------------------------------------------------------------------------------


def _load_results(out: Path) -> list[dict[str, Any]]:
    return [json.loads(p.read_text()) for p in sorted((out / "runs").glob(f"*/seed*/{RESULT_FILE}"))]


def _mean_std(values: Sequence[float]) -> tuple[float, float | None]:
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if arr.size == 0:
        return float("nan"), None
    return float(arr.mean()), (float(arr.std(ddof=1)) if arr.size > 1 else None)


def _fmt(mean: float, std: float | None, digits: int = 3) -> str:
    if not math.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f}" + (f" ± {std:.{digits}f}" if std is not None else "")


def _rows_for_main(results: list[dict], constant: dict, order: Sequence[str]) -> list[tuple[str, str, list[dict]]]:
    """(label, key, [scored variants per seed]) for the main tables, GPR twice (mean-only and probabilistic)."""
    from estimator.models.registry import get_spec

    groups: dict[str, list[dict]] = {}
    for r in results:
        if r["table"] == "main":
            groups.setdefault(r["run_id"], []).append(r)
    rows = []
    for rid in order:
        if rid not in groups:
            continue
        label = get_spec(groups[rid][0]["model"]).label
        if "scored_mean_only" in groups[rid][0]:
            rows.append((f"{label} (mean only, as the authors)", rid, [g["scored_mean_only"] for g in groups[rid]]))
            rows.append((f"{label} (with its variance)", rid + "+var", [g["scored"] for g in groups[rid]]))
        else:
            rows.append((label, rid, [g["scored"] for g in groups[rid]]))
    rows.append(("constant (train mean/std)", "constant", [constant["scored"]]))
    return rows


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    os.replace(tmp, path)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def write_report(out_dir: str | os.PathLike[str]) -> Path:
    """Tables (Markdown + CSV), figures and the findings check from the result files in ``out_dir``."""
    out = Path(out_dir)
    record = json.loads((out / "benchmark.json").read_text())
    prof = BenchmarkProfile.from_dict(record["profile"], "benchmark.json")
    results = _load_results(out)
    constant = json.loads((out / "constant" / RESULT_FILE).read_text())
    order = [r.run_id for r in plan_runs(prof) if r.table == "main"]
    rows = _rows_for_main(results, constant, order)
    delays = [str(ms) for ms in prof.delays_ms]
    md = [f"# Benchmark `{prof.name}`", "", prof.description, "",
          f"Generated by `fdn benchmark` from `{out}`; config hash `{record['config_hash']}`, code "
          f"`{record['code_version'].get('git_describe', record['code_version']['package_version'])}`, data "
          f"fingerprint `{record['data_fingerprint'][:12]}`.", "",
          f"Train episodes: {', '.join(record['split']['train'])}. Test episodes ("
          + ("scored whole, every window" if prof.segment_s is None else
             f"centred {prof.segment_s:g} s of windows of each, NOT the whole episodes")
          + f"): {', '.join(record['split']['test'])}"
          + ("" if prof.ablation_segment_s is None else
             f"; Table V on the centred {prof.ablation_segment_s:g} s of windows of each test episode")
          + f". Seeds: {prof.seeds}"
          + (f" (+ {prof.extra_seeds} for FDN and the {prof.best_baselines} best baselines)" if prof.extra_seeds
             else "") + "; values are mean ± std over seeds where there are several.", ""]
    tables = (("II", "wrmse", "HF wRMSE"), ("III", "prmse", "LF pRMSE"), ("IV", "crps", "CRPS"))
    summary: dict[str, dict[str, dict[str, float]]] = {}
    for number, metric, title in tables:
        header = ["model"] + [f"{ms} ms [{u}]" for ms in delays for u in ("N", "Nm")]
        md_rows, csv_rows = [], []
        for label, key, variants in rows:
            cells, raw = [], []
            for ms in delays:
                for group in ("F", "T"):
                    mean, std = _mean_std([v["delays"][ms][metric][group] for v in variants])
                    cells.append(_fmt(mean, std))
                    raw += [mean, std if std is not None else ""]
                    summary.setdefault(key, {}).setdefault(f"{metric}@{ms}", {})[group] = mean
            for ms in delays:
                per_seed = [v["delays"][ms][f"{metric}_norm"]["All"] for v in variants]
                summary[key].setdefault(f"{metric}_norm@{ms}", {})["All"] = _mean_std(per_seed)[0]
                summary[key][f"{metric}_norm@{ms}_seeds"] = per_seed
            md_rows.append([label, *cells])
            csv_rows.append([label, len(variants), *raw])
        md += [f"## Table {number}: {title} at t_delay = " + ", ".join(f"{d} ms" for d in delays), "",
               _md_table(header, md_rows), ""]
        csv_header = ["model", "n_seeds"] + [f"{ms}ms_{g}_{s}" for ms in delays for g in ("N", "Nm")
                                             for s in ("mean", "std")]
        _write_csv(out / f"table{number}_{metric}.csv", csv_header, csv_rows)

    # Table V
    abl = [r for r in results if r["model"] == "fdn" and r.get("all_horizons")]
    if prof.ablations and abl:
        by: dict[str, list[dict]] = {}
        for r in abl:
            by.setdefault(r["run_id"], []).append(r)
        ref = {m: _mean_std([r["all_horizons"][f"{m}_norm"]["All"] for r in by.get("fdn", [])])[0]
               for m in ("wrmse", "prmse", "crps")}
        header = ["variant", "HF wRMSE", "LF pRMSE", "CRPS"]
        md_rows, csv_rows = [], []
        for rid in [f"fdn-{a}" for a in ABLATION_ORDER] + ["fdn"]:
            if rid not in by:
                continue
            cells, raw = [], []
            for m in ("wrmse", "prmse", "crps"):
                mean, std = _mean_std([r["all_horizons"][f"{m}_norm"]["All"] for r in by[rid]])
                rel = (mean / ref[m] - 1.0) * 100.0 if rid != "fdn" and ref[m] else None
                cells.append(_fmt(mean, std, 4) + (f" ({rel:+.1f} %)" if rel is not None else ""))
                raw += [mean, rel if rel is not None else ""]
            label = "FDN" if rid == "fdn" else ABLATION_LABELS[rid[4:]]
            md_rows.append([label, *cells])
            csv_rows.append([label, len(by[rid]), *raw])
            summary.setdefault(rid, {})["ablation"] = {m: raw[2 * i] for i, m in enumerate(("wrmse", "prmse",
                                                                                           "crps"))}
        md += ["## Table V: ablations (normalised scale, all horizon steps 1-100, All channels; change vs FDN)", "",
               _md_table(header, md_rows), ""]
        _write_csv(out / "tableV_ablation.csv", ["variant", "n_seeds", "wrmse", "wrmse_rel_%", "prmse",
                                                 "prmse_rel_%", "crps", "crps_rel_%"], csv_rows)
        if len(by.get("fdn", [])) > 1:  # FDN's own seed-to-seed spread (half range, %): the ablations' resolution
            spread = {}
            for m in ("wrmse", "prmse", "crps"):
                values = [r["all_horizons"][f"{m}_norm"]["All"] for r in by["fdn"]]
                spread[m] = 50.0 * (max(values) - min(values)) / ref[m] if ref[m] else 0.0
            summary["fdn"]["ablation_spread"] = spread

    # calibration
    ms0 = delays[0]
    prob_rows, csv_rows = [], []
    pit_data = {}
    for label, key, variants in rows:
        if key == "constant":
            continue
        cov = [v["delays"][ms0].get("coverage") for v in variants]
        if not cov[0]:
            continue
        c50 = _mean_std([c["0.5"]["All"] for c in cov])
        c90 = _mean_std([c["0.9"]["All"] for c in cov])
        prob_rows.append([label, _fmt(*c50), _fmt(*c90)])
        csv_rows.append([label, c50[0], c90[0]])
        pit_data[label] = variants[0]["delays"][ms0]["pit_histogram"]
    if prob_rows:
        md += [f"## Calibration of the probabilistic models at {ms0} ms (All channels)", "",
               "Empirical coverage of the central 50 % and 90 % predictive intervals (ideal: 0.50 and 0.90); "
               "PIT histograms in `figures/pit_histograms.png`.", "",
               _md_table(["model", "coverage 50 %", "coverage 90 %"], prob_rows), ""]
        _write_csv(out / "calibration.csv", ["model", "coverage_50", "coverage_90"], csv_rows)

    # efficiency
    eff_rows, csv_rows = [], []
    by_run: dict[str, list[dict]] = {}
    for r in results:
        by_run.setdefault(r["run_id"], []).append(r)
    for rid in [r.run_id for r in plan_runs(prof)]:
        if rid not in by_run:
            continue
        rs = by_run[rid]
        lat = _mean_std([r["latency"]["mean_ms"] for r in rs])
        sps = _mean_std([r["train_samples_per_s"] for r in rs])
        label = rs[0]["label"]
        eff_rows.append([label, f"{rs[0]['params']:,}", _fmt(*lat, 2), _fmt(sps[0], None, 0),
                         str(rs[0].get("train_steps"))])
        csv_rows.append([label, rs[0]["params"], lat[0], sps[0], rs[0].get("train_steps")])
    md += ["## Efficiency", "", "Batch-1 latency: mean of timed forward passes on 1 CPU thread (after 10 warm-up "
           "passes). Training samples/s: the trainer's measured throughput on this machine.", "",
           _md_table(["model", "parameters", "batch-1 latency [ms]", "training samples/s", "steps"], eff_rows), ""]
    _write_csv(out / "efficiency.csv", ["model", "params", "latency_ms", "train_samples_per_s", "train_steps"],
               csv_rows)

    md += ["## Findings of the paper, checked on these results", ""] + _findings(summary, rows) + [""]
    figures = _figures(out, results, constant, rows, pit_data, prof)
    md += ["## Figures", ""] + [f"- `{p.relative_to(out)}`" for p in figures] + [""]
    path = out / "results.md"
    _atomic_write(path, "\n".join(md))
    return path


def _findings(summary: dict, rows: list) -> list[str]:
    """The paper's claims (issue 10) evaluated on the measured numbers; each line says holds / does not hold."""
    out = []
    keys = [key for _, key, _ in rows if key not in ("constant",)]
    if "fdn" not in summary:
        return ["- FDN was not part of this profile."]
    det = [k for k in keys if k != "fdn" and k not in ("patchtst_gaussian", "gpr+var")]
    for ms in ("100", "1000"):
        if f"wrmse_norm@{ms}" not in summary["fdn"]:
            continue

        def val(k: str, metric: str, ms: str = ms) -> float:
            return summary[k][f"{metric}_norm@{ms}"]["All"]

        fdn_w = val("fdn", "wrmse")

        def spread(k: str, metric: str, ms: str = ms) -> str:
            vals = summary[k][f"{metric}_norm@{ms}_seeds"]
            return f" ({len(vals)} seeds: {min(vals):.3f}–{max(vals):.3f})" if len(vals) > 1 else ""
        if det:
            best_det = min(det, key=lambda k: val(k, "wrmse"))
            ratio = fdn_w / val(best_det, "wrmse")
            out.append(f"- {ms} ms: FDN wRMSE / best deterministic baseline ({best_det}) = {ratio:.2f} "
                       f"(target <= 0.6): {'holds' if ratio <= 0.6 else 'does not hold'}.")
        others = [k for k in keys if k != "fdn"]
        if others:
            best_w = min(others, key=lambda k: val(k, "wrmse"))
            holds = fdn_w <= val(best_w, "wrmse")
            out.append(f"- {ms} ms: FDN wRMSE {fdn_w:.3f}{spread('fdn', 'wrmse')} vs best other {best_w} "
                       f"{val(best_w, 'wrmse'):.3f}{spread(best_w, 'wrmse')}: "
                       f"lowest wRMSE {'holds' if holds else 'does not hold'}.")
            best_c = min(others, key=lambda k: val(k, "crps"))
            holds = val("fdn", "crps") <= val(best_c, "crps")
            out.append(f"- {ms} ms: FDN CRPS {val('fdn', 'crps'):.3f}{spread('fdn', 'crps')} vs best other {best_c} "
                       f"{val(best_c, 'crps'):.3f}{spread(best_c, 'crps')}: "
                       f"lowest CRPS {'holds' if holds else 'does not hold'}.")
            best_p = min(others, key=lambda k: val(k, "prmse"))
            rel = val("fdn", "prmse") / val(best_p, "prmse") - 1.0
            out.append(f"- {ms} ms: FDN pRMSE is {rel * 100:+.1f} % vs the best other ({best_p}) (target within "
                       f"+5 %): {'holds' if rel <= 0.05 else 'does not hold'}; FDN pRMSE "
                       f"{val('fdn', 'prmse'):.3f}{spread('fdn', 'prmse')}.")
        if "patchtst" in summary and "patchtst_gaussian" in summary:
            dw = val("patchtst_gaussian", "wrmse") / val("patchtst", "wrmse") - 1.0
            dp = val("patchtst_gaussian", "prmse") / val("patchtst", "prmse") - 1.0
            seeds = ""
            g = {m: summary["patchtst_gaussian"][f"{m}_norm@{ms}_seeds"] for m in ("wrmse", "prmse")}
            b = {m: summary["patchtst"][f"{m}_norm@{ms}_seeds"] for m in ("wrmse", "prmse")}
            if len(g["wrmse"]) > 1 and len(g["wrmse"]) == len(b["wrmse"]):
                n_hold = sum(gw < bw and gp > bp for gw, bw, gp, bp in zip(g["wrmse"], b["wrmse"], g["prmse"],
                                                                          b["prmse"], strict=True))
                seeds = f"; seed by seed it holds for {n_hold} of {len(g['wrmse'])}"
            out.append(f"- {ms} ms: PatchTST-Gaussian vs PatchTST: wRMSE {dw * 100:+.1f} %, pRMSE {dp * 100:+.1f} % "
                       f"(paper: wRMSE better, pRMSE worse): "
                       f"{'holds' if dw < 0 and dp > 0 else 'does not hold'} on the seed mean{seeds}.")
    for rid, name in (("fdn-wo_reshead", "w/o ResHead"), ("fdn-wo_trdhead", "w/o TrdHead")):
        if rid in summary and "ablation" in summary[rid] and "ablation" in summary.get("fdn", {}):
            a, f = summary[rid]["ablation"], summary["fdn"]["ablation"]
            worse = [m for m in ("wrmse", "prmse", "crps") if a[m] > f[m]]
            spread = summary["fdn"].get("ablation_spread")
            within = [m for m in ("wrmse", "prmse", "crps") if spread and abs(a[m] / f[m] - 1) * 100 <= spread[m]]
            note = ""
            if spread:
                note = (f" (FDN's own seed spread: ±{spread['wrmse']:.1f} / ±{spread['prmse']:.1f} / "
                        f"±{spread['crps']:.1f} %" + (f"; within it: {', '.join(within)}" if within else "") + ")")
            out.append(f"- Table V: {name} changes wRMSE {100 * (a['wrmse'] / f['wrmse'] - 1):+.1f} %, pRMSE "
                       f"{100 * (a['prmse'] / f['prmse'] - 1):+.1f} %, CRPS {100 * (a['crps'] / f['crps'] - 1):+.1f} %"
                       f": {'hurts (' + ', '.join(worse) + ')' if worse else 'does not hurt'}{note}.")
    return out


def _figures(out: Path, results: list, constant: dict, rows: list, pit_data: dict,
             prof: BenchmarkProfile) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    # per-horizon curves
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    palette = plt.get_cmap("tab20").colors
    for i, (label, key, variants) in enumerate(rows):
        curves = variants[0]["curves"]
        if not curves["horizon"]:
            continue
        style = {"lw": 2.2, "color": "k"} if key == "fdn" else ({"ls": ":", "color": "grey"} if key == "constant"
                                                                else {"lw": 1.0, "color": palette[i % 20]})
        for ax, m in zip(axes, ("wrmse_norm", "prmse_norm", "crps_norm"), strict=True):
            vals = np.mean([v["curves"][m] for v in variants], axis=0)
            ax.plot(np.asarray(curves["horizon"]) * 10, vals, label=label, **style)
    for ax, title in zip(axes, ("HF wRMSE", "LF pRMSE", "CRPS"), strict=True):
        ax.set_title(f"{title} (normalised, All) vs horizon")
        ax.set_xlabel("horizon t_delay [ms]")
        ax.grid(alpha=0.3)
    axes[-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.tight_layout()
    paths.append(fig_dir / "horizon_curves.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    # PIT histograms
    if pit_data:
        n = len(pit_data)
        fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.0), squeeze=False)
        for ax, (label, hist) in zip(axes[0], pit_data.items(), strict=True):
            k = len(hist)
            ax.bar((np.arange(k) + 0.5) / k, hist, width=1.0 / k, color="tab:blue", edgecolor="white")
            ax.axhline(1.0 / k, color="k", ls="--", lw=1)
            ax.set_title(label, fontsize=9)
            ax.set_xlabel("PIT")
        axes[0, 0].set_ylabel("fraction")
        fig.suptitle(f"PIT histograms at {prof.delays_ms[0]} ms (uniform = calibrated)")
        fig.tight_layout()
        paths.append(fig_dir / "pit_histograms.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    # Fig. 6: reconstructions
    firsts = {}
    for r in results:
        if r["table"] == "main" and r["seed"] == prof.seeds[0] and r.get("figure"):
            firsts[r["run_id"]] = r
    chosen = [k for k in ("fdn", "gpr", "patchtst_gaussian") if k in firsts] or list(firsts)[:3]
    if chosen:
        episodes = list(firsts[chosen[0]]["figure"])
        n_rows = 2 * len(episodes)
        fig, axes = plt.subplots(n_rows, len(chosen), figsize=(5.2 * len(chosen), 2.3 * n_rows), squeeze=False,
                                 sharex="row")
        colors = {"fdn": "tab:red", "gpr": "tab:green", "patchtst_gaussian": "tab:blue"}
        for j, rid in enumerate(chosen):
            for e, ep in enumerate(episodes):
                data = firsts[rid]["figure"].get(ep)
                if data is None:
                    continue
                t = np.asarray(data["t"])
                for c, cname in enumerate(("fx [N]", "my [Nm]")):
                    ax = axes[2 * e + c, j]
                    lab = np.asarray(data["label"])[:, c]
                    mean = np.asarray(data["mean"])[:, c]
                    color = colors.get(rid, "tab:purple")
                    if data["std"] is not None:
                        s = np.asarray(data["std"])[:, c]
                        ax.fill_between(t, mean - 3 * s, mean + 3 * s, color=color, alpha=0.18, lw=0,
                                        label="μ ± 3σ")
                    ax.plot(t, lab, color="0.35", lw=0.7, label="measured")
                    if rid == "fdn":  # the decomposition: trend dashed and thin, under the mean
                        ax.plot(t, np.asarray(data["trend"])[:, c], color="k", lw=1.0, ls="--", label="trend",
                                zorder=2)
                    ax.plot(t, mean, color=color, lw=0.9, label="mean μ", zorder=3)
                    ax.set_ylabel(f"{ep}\n{cname}", fontsize=8)
                    ax.grid(alpha=0.3)
                    if 2 * e + c == 0:
                        ax.set_title(firsts[rid]["label"])
                    if 2 * e + c == n_rows - 1:
                        ax.set_xlabel("time [s]")
            axes[0, j].legend(fontsize=7, loc="upper right", ncol=2)
        fig.suptitle(f"Test-episode reconstructions at t_delay = {prof.delays_ms[0]} ms (f_x, m_y)")
        fig.tight_layout()
        paths.append(fig_dir / "fig6_reconstructions.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
