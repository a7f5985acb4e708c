"""Closed-loop evaluation of wrench estimators: the impedance controller with every wrench source, on
``fdn_env/ForceGrinding-v0`` (``fdn closed-loop``).

One **row** is a (name, controller, wrench source) pair; each is run over the same seeded episodes of both sessions
(seed ``k`` of session ``s`` draws the same set-point, material and feed for every row):

================  =================================================================================
row               controller ← source
================  =================================================================================
``sensor``        impedance ← true F/T sensor (offset-free, base frame; privileged)
``delayed``       impedance ← the sensor delayed by 100 ms
``fdn``           impedance ← FDN delay-compensated forecast (``estimator.sources.FDNSource``)
``fused``         impedance ← Kalman fusion of FDN and the model observer (:mod:`policies.fusion`)
``observer``      impedance ← model-based observer only (:mod:`policies.observer`)
``<name>``        impedance ← any other registered source (``estimator.sources.register_source``)
``baseline``      impedance ← a baseline checkpoint (``baseline_checkpoint``, e.g. the best of ``fdn benchmark``)
                  through ``FDNSource``
``open_loop``     scripted infeed to a fixed depth, no force feedback (:class:`policies.impedance.OpenLoopFeed`)
``rl:<run>``      a trained SB3 policy (``--policies DIR``: ``fdn train-policy`` run directories) with its own
                  wrench observation and normaliser
================  =================================================================================

Per tick the harness feeds ``(q, Δp, F/T in base)`` of the env to the row's source, writes ``wrench_mean``,
``wrench_std``, ``wrench_valid`` into the observation (the keys of the wrench-observation wrappers) and asks the
policy for an action (``predict``). Optional **dropout** (``--dropout-at S --dropout-s 0.5``): the estimator's
input is NaN for that window (``--dropout-mode nan``), missing (``missing``: the source is not called and its last
output held, flagged invalid) or the estimator raises (``raise``) — the fused row then coasts on the observer.

Results: ``<out>/episodes/<row>__<session>__<seed>.json`` (one atomic file per row × episode: metrics, NIS,
timing; the traces in a sibling ``.npz``), so an interrupted run resumes where it stopped; ``<out>/config.json``
(arguments, code version and git commit, machine and package versions: :mod:`estimator.provenance`);
``<out>/closed_loop.md`` / ``.csv`` (mean ± std per row and session; with ``--policies`` also a table per RL training
mode, mean ± std over its seeds, with the share of the proprio → sensor return gap each mode closes, and
``rl_modes.csv``); ``<out>/figures/*.png`` (true normal force, each source's estimate with its ±3σ band, the
set-point).
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from estimator.provenance import code_version, runtime
from policies.force_metrics import METRIC_DESCRIPTIONS, METRIC_KEYS, episode_force_metrics

__all__ = [
    "ClosedLoopConfig", "Row", "DEFAULT_ROWS", "run_episode", "build_rows", "run_closed_loop", "summarise_rows",
    "format_table", "metric_legend", "plot_traces", "code_version", "TABLE_COLUMNS", "summarise_rl_modes",
    "format_rl_modes", "RL_MODE_COLUMNS",
]

DEFAULT_ROWS = ("sensor", "delayed", "fdn", "fused", "observer", "open_loop")
TABLE_COLUMNS = (METRIC_KEYS[0], "mean_force_error_N", *METRIC_KEYS[1:], "estimate_bias_N", "nis_per_dof",
                 "wall_per_sim")
RL_MODE_COLUMNS = (METRIC_KEYS[0], "mean_force_error_N", *METRIC_KEYS[1:4], "return")
_EXTRA_DESCRIPTIONS = {
    "estimate_bias_N": ("N", "mean of the source's normal-force estimate minus the true normal force while in "
                        "contact (what the controller was told, against what happened)", "closer to 0"),
    "nis_per_dof": ("-", "mean NIS / measurement dof of the fused Kalman filter (1 = consistent)", "closer to 1"),
    "wall_per_sim": ("-", "episode wall time / simulated time (controller + estimator + physics)", "lower is better"),
}


@dataclass
class ClosedLoopConfig:
    """Settings of one ``fdn closed-loop`` run.

    Attributes:
        rows: row names (see the module docstring).
        sessions: sessions to run; ``episodes`` seeds each (seeds ``seed0 .. seed0 + episodes - 1``).
        episodes: episodes per session.  seed0: first seed.
        episode_seconds: feed phase per episode, s (None: the env's default).
        checkpoint: FDN checkpoint (path or "default").
        fdn_horizon_s: FDN forecast horizon used by the controller and the fusion, s.
        fused_primary: the learned source the ``fused`` row fuses with the observer (a registered name).
        policies_dir: directory of trained SB3 policies (``*.zip``) to add as rows, or None.
        baseline_checkpoint: checkpoint of an estimator baseline (any model ``FDNSource`` loads); adds the
            ``baseline`` row.
        dropout_at_s, dropout_s, dropout_mode: estimator dropout window (None: none), s, s, nan|missing|raise.
        gains: impedance gain overrides (fields of ``ImpedanceGains``).
        fusion: ``FusionConfig`` overrides of the fused row.
        env_kwargs: ``gym.make`` overrides of ``fdn_env/ForceGrinding-v0``.
        figure_episodes: how many episodes per session get a trace figure.
        actuation_signal: what the env's J2–J4 pressure channels report (``SimConfig.actuation_signal``):
            ``"differential"`` (Δp, the paper's transducers) or ``"load"`` (p_A − (A_B/A_A) p_B of two chamber
            transducers). With ``"load"`` the observer reads it with ``pressure_model="load"`` and the fused row's
            bias state defaults to the learned primary (``docs/dev/loop-bias-notes.md``, finding 6); the FDN
            checkpoints must have been trained on that signal (checked).
    """

    rows: tuple[str, ...] = DEFAULT_ROWS
    sessions: tuple[str, ...] = ("soft", "stiff")
    episodes: int = 10
    seed0: int = 0
    episode_seconds: float | None = None
    checkpoint: str = "default"
    fdn_horizon_s: float = 0.1
    fused_primary: str = "fdn"
    policies_dir: str | None = None
    baseline_checkpoint: str | None = None
    dropout_at_s: float | None = None
    dropout_s: float = 0.5
    dropout_mode: str = "nan"
    gains: dict[str, Any] = field(default_factory=dict)
    fusion: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    figure_episodes: int = 1
    actuation_signal: str = "differential"

    def __post_init__(self) -> None:
        from fdn_env.sim import ACTUATION_SIGNALS

        if self.actuation_signal not in ACTUATION_SIGNALS:
            raise ValueError(f"ClosedLoopConfig.actuation_signal must be one of {ACTUATION_SIGNALS}, "
                             f"got {self.actuation_signal!r}")
        from policies.pressure_signal import env_actuation_signal

        given = env_actuation_signal(self.env_kwargs)
        if self.env_kwargs.get("sim_config") is not None and given != self.actuation_signal:
            raise ValueError(f"ClosedLoopConfig: env_kwargs sim_config actuation_signal {given!r} contradicts "
                             f"actuation_signal {self.actuation_signal!r}")
        if int(self.episodes) != self.episodes or self.episodes < 1:
            raise ValueError(f"ClosedLoopConfig.episodes must be a positive integer, got {self.episodes!r}")
        if self.dropout_mode not in ("nan", "missing", "raise"):
            raise ValueError(f"ClosedLoopConfig.dropout_mode must be nan, missing or raise, got {self.dropout_mode!r}")
        for s in self.sessions:
            if s not in ("soft", "stiff"):
                raise ValueError(f"ClosedLoopConfig.sessions: {s!r} is not 'soft' or 'stiff'")
        self.rows = tuple(self.rows)
        self.sessions = tuple(self.sessions)


@dataclass
class Row:
    """One row of the comparison: a policy factory and a source factory (None: no wrench observation needed)."""

    name: str
    make_policy: Callable[[Any], Any]
    make_source: Callable[[Any], Any] | None
    kind: str = "impedance"
    obs_transform: Callable[[dict], Any] | None = None
    settings: dict[str, Any] = field(default_factory=dict)  # resolved settings its episodes depend on (resume key)


class _Dropout:
    """Wraps a source; inside [t0, t0 + duration) its input is NaN, missing (held, invalid) or it raises."""

    def __init__(self, source: Any, t0: float, duration: float, mode: str, dt: float):
        self.source = source
        self.n_streams = source.n_streams
        self.horizons_s = tuple(source.horizons_s)
        self.privileged = bool(getattr(source, "privileged", False))
        self.k0 = int(round(t0 / dt))
        self.k1 = self.k0 + max(int(round(duration / dt)), 1)
        self.mode = mode
        self.k = 0
        self._last = None

    def reset(self, stream_ids: Any = None, **kwargs: Any) -> None:
        self.k = 0
        self._last = None
        self.source.reset(stream_ids, **kwargs)

    def update(self, q, u, measurement=None):
        k = self.k
        self.k += 1
        inside = self.k0 <= k < self.k1
        if inside and self.mode == "raise":
            raise RuntimeError("injected estimator failure (dropout test)")
        if inside and self.mode == "missing" and self._last is not None:
            est = self._last
            return type(est)(est.mean.copy(), est.std.copy(), np.zeros_like(est.valid), est.warm.copy())
        if inside:
            q = np.full_like(np.asarray(q, dtype=np.float64), np.nan)
            u = np.full_like(np.asarray(u, dtype=np.float64), np.nan)
            measurement = None if measurement is None else np.full_like(np.asarray(measurement, float), np.nan)
        est = self.source.update(q, u, measurement)
        self._last = est
        return est

    def __getattr__(self, name: str) -> Any:  # nis_log, consistency, ... of the wrapped source
        if name == "source":
            raise AttributeError(name)
        return getattr(self.source, name)


def _augment(obs: dict, est: Any) -> dict:
    """``obs`` plus the wrench-observation keys of stream 0 of ``est`` (float32, flattened (H·6,))."""
    out = dict(obs)
    out["wrench_mean"] = np.asarray(est.mean[0], dtype=np.float32).reshape(-1)
    out["wrench_std"] = np.asarray(est.std[0], dtype=np.float32).reshape(-1)
    out["wrench_valid"] = np.array([1.0 if bool(est.valid[0]) else 0.0], dtype=np.float32)
    return out


def run_episode(env: Any, policy: Any, source: Any | None, seed: int, options: dict | None = None,
                obs_transform: Callable[[dict], Any] | None = None) -> dict[str, Any]:
    """Run one seeded episode of ``policy`` (fed by ``source``; None: plain observations) on ``env``.

    Returns:
        dict with ``metrics`` (contract §5 + ``nis_*`` when the source logs NIS + timing) and ``traces``
        (per tick: ``t``, ``normal_force``, ``setpoint``, ``estimate`` (normal force of the source's estimate, N),
        ``estimate_std``, ``valid``, ``action``, ``contact``, ``depth_error``, ``over_limit`` and the impedance
        controller's infeed ``speed_limit`` (m/s, NaN for other policies); arrays).
    """
    from fdn_env.envs.force_grinding_env import normal_force

    if hasattr(policy, "reset"):
        policy.reset()
    if source is not None:
        source.reset(None)
        nis_start = len(getattr(source, "nis_log", []))
    obs, info = env.reset(seed=int(seed), options=options)
    base = env.unwrapped
    dt = float(base.dt)
    tr: dict[str, list] = {k: [] for k in ("t", "normal_force", "setpoint", "estimate", "estimate_std", "valid",
                                           "action", "contact", "depth_error", "speed_limit", "over_limit")}
    fn, sp, contact, depth_err = [], [], [], []
    episode_start = np.ones(1, dtype=bool)
    state = None
    total = 0.0
    t_est = t_pol = 0.0
    t_wall = time.perf_counter()
    steps = 0
    while True:
        if source is not None:
            t0 = time.perf_counter()
            est = source.update(obs["q"][None].astype(np.float64), obs["dp"][None].astype(np.float64),
                                np.asarray(info["ft_base"], dtype=np.float64)[None])
            t_est += time.perf_counter() - t0
            pobs = _augment(obs, est)
            w_mean, w_std, w_valid = est.mean[0, 0], est.std[0, 0], bool(est.valid[0])
        else:
            pobs = obs
            w_mean, w_std, w_valid = np.full(6, np.nan), np.full(6, np.nan), False
        t0 = time.perf_counter()
        action, state = policy.predict(obs_transform(pobs) if obs_transform else pobs, state=state,
                                       episode_start=episode_start, deterministic=True)
        t_pol += time.perf_counter() - t0
        episode_start = np.zeros(1, dtype=bool)
        obs, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32).reshape(1))
        steps += 1
        total += float(reward)
        tr["t"].append(info["t"])
        tr["normal_force"].append(info["normal_force"])
        tr["setpoint"].append(info["force_setpoint"])
        tr["estimate"].append(normal_force(w_mean) if np.all(np.isfinite(w_mean)) else np.nan)
        tr["estimate_std"].append(float(w_std[2]))
        tr["valid"].append(w_valid)
        tr["action"].append(float(np.asarray(action).reshape(-1)[0]))
        tr["contact"].append(bool(info["contact"]))
        tr["depth_error"].append(float(info["depth_error"]))
        tr["over_limit"].append(bool(info["over_limit"]))
        last = getattr(policy, "last", None)
        tr["speed_limit"].append(float(last["speed_limit"][0]) if isinstance(last, dict) and "speed_limit" in last
                                 else np.nan)
        if not info.get("static", False):
            fn.append(info["normal_force"])
            sp.append(info["force_setpoint"])
            contact.append(info["contact"])
            depth_err.append(info["depth_error"])
        if terminated or truncated:
            break
    wall = time.perf_counter() - t_wall
    metrics = episode_force_metrics(np.asarray(fn), np.asarray(sp), np.asarray(contact, dtype=bool),
                                    float(info["removed_volume"]), np.asarray(depth_err), dt,
                                    float(info["force_limit"]), episode_return=total)
    metrics.update(steps=float(steps), sim_s=steps * dt, wall_s=wall, wall_per_sim=wall / (steps * dt),
                   estimator_ms_per_step=1e3 * t_est / steps, policy_ms_per_step=1e3 * t_pol / steps,
                   setpoint_N=float(info["force_setpoint"]), strength_scale=float(info.get("strength_scale", np.nan)),
                   feed_mm_s=1e3 * float(info.get("feed", np.nan)), terminated=float(bool(terminated)),
                   valid_fraction=float(np.mean(tr["valid"])) if source is not None else float("nan"))
    est_a = np.asarray(tr["estimate"], dtype=np.float64)
    scored = np.asarray(tr["contact"], dtype=bool) & np.isfinite(est_a)
    metrics["estimate_bias_N"] = (float(np.mean(est_a[scored] - np.asarray(tr["normal_force"])[scored]))
                                  if scored.any() else float("nan"))
    log = getattr(source, "nis_log", None) if source is not None else None
    if log is not None and hasattr(source, "consistency"):
        from policies.fusion import nis_consistency

        rows = np.asarray(log[nis_start:], dtype=np.float64).reshape(-1, 3)
        c = nis_consistency(rows[:, 1], rows[:, 2])
        metrics.update(nis_mean=c["mean_nis"], nis_dof=c["mean_dof"], nis_per_dof=c["mean_nis_per_dof"],
                       nis_lo=c["lo"], nis_hi=c["hi"], nis_frac_in_step_interval=c["frac_in_step_interval"])
    else:
        metrics["nis_per_dof"] = float("nan")
    traces = {k: np.asarray(v) for k, v in tr.items()}
    return {"metrics": metrics, "traces": traces}


# ------------------------------------------------------------------------------------------------------------------
# rows
# ------------------------------------------------------------------------------------------------------------------
def _guard(source: Any) -> Any:
    from estimator.sources import GuardedSource

    return GuardedSource(source)


def _dropped(cfg: ClosedLoopConfig, source: Any, dt: float) -> Any:
    if cfg.dropout_at_s is None:
        return source
    return _Dropout(source, cfg.dropout_at_s, cfg.dropout_s, cfg.dropout_mode, dt)


def _impedance(cfg: ClosedLoopConfig) -> Callable[[Any], Any]:
    from policies.impedance import ImpedanceController

    def make(env: Any) -> Any:
        return ImpedanceController.from_config(env=env, **cfg.gains)

    return make


def _source_factory(name: str, cfg: ClosedLoopConfig) -> Callable[[Any], Any]:
    """Factory env -> wrench source (guarded, with the configured dropout) for row ``name``."""
    import policies  # noqa: F401  (registers "observer" and "fused")
    from estimator.sources import make_source
    from fdn_env.wrappers import check_u_kind
    from policies.pressure_signal import source_defaults

    hs = (float(cfg.fdn_horizon_s),)

    def make(env: Any) -> Any:
        base = env.unwrapped
        static_s = float(getattr(base, "static_seconds", 0.5))
        dt = float(base.dt)
        if name in ("sensor", "delayed"):
            src = make_source(name, horizons_s=hs, static_s=static_s)
        elif name == "fdn":
            src = make_source("fdn", forecaster=cfg.checkpoint, horizons_s=hs, static_s=static_s)
        elif name == "baseline":
            if not cfg.baseline_checkpoint:
                raise ValueError("closed-loop: the 'baseline' row needs baseline_checkpoint (--baseline CKPT)")
            src = make_source("fdn", forecaster=cfg.baseline_checkpoint, horizons_s=hs, static_s=static_s)
        elif name == "fused":
            extra = {"forecaster": cfg.checkpoint} if cfg.fused_primary == "fdn" else {}
            observer_kwargs = source_defaults("fused", cfg.actuation_signal).get("observer_kwargs", {})
            src = make_source("fused", primary=cfg.fused_primary, horizons_s=hs, static_s=static_s,
                              config=_fusion_overrides(cfg), observer_kwargs=observer_kwargs, **extra)
            check_u_kind(env, src)
            # the dropout hits the learned estimator only: the fusion coasts on the observer
            src.primary = _dropped(cfg, src.primary, dt)
            return _guard(src)
        elif name == "observer":
            src = make_source("observer", horizons_s=hs, static_s=static_s,
                              **source_defaults("observer", cfg.actuation_signal))
        else:  # any other registered source (e.g. a baseline): try the protocol's common keywords
            try:
                src = make_source(name, horizons_s=hs, static_s=static_s)
            except TypeError:
                src = make_source(name)
        check_u_kind(env, src)  # a learned source must get the signal it was trained on
        return _guard(_dropped(cfg, src, dt))

    return make


def _fusion_overrides(cfg: ClosedLoopConfig) -> dict[str, Any]:
    """The fused row's ``FusionConfig`` overrides: the signal's defaults (:mod:`policies.pressure_signal`), then
    ``cfg.fusion``."""
    from policies.pressure_signal import source_defaults

    return {**source_defaults("fused", cfg.actuation_signal).get("config", {}), **cfg.fusion}


def _rl_rows(cfg: ClosedLoopConfig) -> list[Row]:
    """One row per trained SB3 run under ``policies_dir`` (a ``fdn train-policy`` run directory, or a directory of
    them at any depth, such as the RL study's ``<obs>/seed<k>``: each holds ``run.json``, ``model.zip`` and
    optionally ``vecnormalize.pkl``). The runs are scored through
    their own evaluation env (``policies.sb3``: the same wrench observation wrapper and observation normaliser as in
    training) with ``policies.force_eval.evaluate_episodes`` — the same seeds, sessions and contract-§5 metrics as
    the other rows (no traces, no NIS)."""
    if not cfg.policies_dir:
        return []
    directory = Path(cfg.policies_dir)
    if not directory.is_dir():
        raise FileNotFoundError(f"closed-loop: --policies {directory} is not a directory")
    if (directory / "run.json").is_file():
        named = {directory.name: directory}
    else:  # a study: runs at any depth, named by their path below it (``fdn/seed0`` -> ``rl:fdn-seed0``)
        named = {"-".join(p.parent.relative_to(directory).parts): p.parent
                 for p in sorted(directory.glob("**/run.json"))}
    if not named:
        raise FileNotFoundError(f"closed-loop: no training run (run.json) in {directory} or its subdirectories")
    return [Row(f"rl:{name}", lambda env, run=run: run, None, "rl") for name, run in named.items()]


def _rl_episode(run_dir: Path, cfg: ClosedLoopConfig, session: str, seed: int, cache: dict) -> dict[str, Any]:
    """Metrics of one seeded episode of the SB3 run ``run_dir`` on ``session`` (cached eval env and model)."""
    from policies.force_eval import evaluate_episodes
    from policies.sb3 import _algo_class, load_run, policy_vec_env, run_env_kwargs

    key = (str(run_dir), session)
    if key not in cache:
        config = load_run(run_dir)
        from policies.pressure_signal import env_actuation_signal

        trained_on = env_actuation_signal(run_env_kwargs(config))
        if trained_on != cfg.actuation_signal:
            raise ValueError(f"closed-loop: the policy {run_dir} was trained with actuation_signal {trained_on!r} "
                             f"(its observation's dp channels), the run uses {cfg.actuation_signal!r}")
        env_kwargs = {**run_env_kwargs(config), **_env_kwargs(cfg), "session": session}
        if cfg.episode_seconds is not None:
            env_kwargs["episode_seconds"] = float(cfg.episode_seconds)
        venv = policy_vec_env(run_dir, seed, env_kwargs)  # the run's source, std convention and normaliser
        cache[key] = (venv, _algo_class(config.algo).load(str(run_dir / "model.zip"), device="cpu"))
    venv, model = cache[key]
    t0 = time.perf_counter()
    row = evaluate_episodes(venv, model, [seed])[0]
    wall = time.perf_counter() - t0
    sim = float(row.get("steps", 0)) * 0.01
    row.update(wall_s=wall, sim_s=sim, wall_per_sim=wall / sim if sim else float("nan"), nis_per_dof=float("nan"))
    row.pop("seed", None)
    return row


def build_rows(cfg: ClosedLoopConfig) -> list[Row]:
    """The :class:`Row` objects of ``cfg.rows`` plus the RL policies of ``cfg.policies_dir``."""
    from policies.impedance import OpenLoopFeed

    rows = []
    names = list(cfg.rows)
    if cfg.baseline_checkpoint and "baseline" not in names:
        names.insert(names.index("open_loop") if "open_loop" in names else len(names), "baseline")
    for name in names:
        if name == "open_loop":
            rows.append(Row("open_loop", lambda env: OpenLoopFeed(env=env), None, "open_loop"))
        else:
            rows.append(Row(name, _impedance(cfg), _source_factory(name, cfg), settings=_row_settings(name, cfg)))
    return rows + _rl_rows(cfg)


# ------------------------------------------------------------------------------------------------------------------
# the run
# ------------------------------------------------------------------------------------------------------------------
def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """``write`` a temporary file beside ``path`` and rename it there: no partial file, and the umask's permissions
    (not mkstemp's 0600: result directories get shared)."""
    from estimator.episodes import umask_file_mode

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, umask_file_mode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _config_key(cfg: ClosedLoopConfig) -> str:
    """What makes an episode result reusable: everything but the row list, the episode count and figures."""
    import hashlib

    d = asdict(cfg)
    for k in ("rows", "episodes", "sessions", "figure_episodes", "policies_dir"):
        d.pop(k)
    if d["actuation_signal"] == "differential":  # the default: keys of runs made before the option stay valid
        d.pop("actuation_signal")
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _row_settings(name: str, cfg: ClosedLoopConfig) -> dict[str, Any]:
    """Resolved settings a row's episodes depend on beyond the run's config: the fused row's
    :class:`~policies.fusion.FusionConfig` with its defaults filled in (so a changed default re-runs that row)."""
    if name != "fused":
        return {}
    from policies.fusion import FusionConfig

    return {"fusion": FusionConfig(**_fusion_overrides(cfg)).as_dict()}


def _row_key(key: str, row: Row) -> str:
    """The reuse key of one row's episodes: the run's key, plus the row's resolved :attr:`Row.settings`."""
    if not row.settings:
        return key
    import hashlib

    resolved = json.dumps(row.settings, sort_keys=True, default=str)
    return hashlib.sha256((key + resolved).encode()).hexdigest()[:16]


def _env_kwargs(cfg: ClosedLoopConfig) -> dict[str, Any]:
    """``cfg.env_kwargs`` with the run's actuation signal in its ``sim_config`` (left out for the default)."""
    from policies.pressure_signal import with_actuation_signal

    return with_actuation_signal(cfg.env_kwargs, cfg.actuation_signal)


def _make_env(cfg: ClosedLoopConfig, session: str) -> Any:
    import gymnasium as gym

    import fdn_env  # noqa: F401  (registers the envs)

    kwargs = _env_kwargs(cfg)
    kwargs["session"] = session
    if cfg.episode_seconds is not None:
        kwargs["episode_seconds"] = float(cfg.episode_seconds)
    return gym.make("fdn_env/ForceGrinding-v0", **kwargs)


def run_closed_loop(cfg: ClosedLoopConfig, out_dir: str | os.PathLike[str], progress: bool = True,
                    resume: bool = True) -> list[dict[str, Any]]:
    """Run every row × session × seed (skipping results already in ``out_dir``), write tables and figures.

    Returns:
        one dict per episode: ``row``, ``session``, ``seed`` and the metrics.
    """
    from tqdm.auto import tqdm

    out = Path(out_dir)
    (out / "episodes").mkdir(parents=True, exist_ok=True)
    key = _config_key(cfg)
    document = {"config": asdict(cfg), "config_key": key, "code": code_version(), "runtime": runtime(),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    _atomic_write(out / "config.json", lambda p: p.write_text(json.dumps(document, indent=2, default=str)))
    rows = build_rows(cfg)
    jobs = [(row, session, cfg.seed0 + k) for row in rows for session in cfg.sessions for k in range(cfg.episodes)]
    results: list[dict[str, Any]] = []
    envs: dict[str, Any] = {}
    built: dict[tuple[str, str], tuple[Any, Any]] = {}
    rl_cache: dict = {}
    bar = tqdm(jobs, desc="closed-loop", unit="episode", disable=not progress)
    for row, session, seed in bar:
        stem = f"{row.name.replace(':', '_')}__{session}__{seed}"
        path = out / "episodes" / f"{stem}.json"
        row_key = _row_key(key, row)
        if resume and path.is_file():
            try:
                doc = json.loads(path.read_text(encoding="utf-8"))
                if doc.get("config_key") == row_key:
                    results.append(doc["result"])
                    continue
            except (json.JSONDecodeError, KeyError):
                pass
        bar.set_postfix_str(f"{row.name} {session} seed {seed}")
        if row.kind == "rl":
            result = {"row": row.name, "session": session, "seed": int(seed),
                      **_rl_episode(row.make_policy(None), cfg, session, seed, rl_cache)}
            _atomic_write(path, lambda p, r=result, k=row_key: p.write_text(json.dumps({"config_key": k, "result": r},
                                                                                       indent=1)))
            results.append(result)
            continue
        env = envs.get(session) or envs.setdefault(session, _make_env(cfg, session))
        if (row.name, session) not in built:
            built[(row.name, session)] = (row.make_policy(env), row.make_source(env) if row.make_source else None)
        policy, source = built[(row.name, session)]
        episode = run_episode(env, policy, source, seed, obs_transform=row.obs_transform)
        result = {"row": row.name, "session": session, "seed": int(seed), **episode["metrics"]}
        traces = episode["traces"]
        _atomic_write(out / "episodes" / f"{stem}.npz", lambda p, tr=traces: _save_npz(p, tr))
        _atomic_write(path, lambda p, r=result, k=row_key: p.write_text(json.dumps({"config_key": k, "result": r},
                                                                                   indent=1)))
        results.append(result)
    for env in envs.values():
        env.close()
    for venv, _ in rl_cache.values():
        venv.close()
    summary = summarise_rows(results)
    table = format_table(summary)
    modes = summarise_rl_modes(results)
    if modes["modes"]:
        table += "\n\n" + format_rl_modes(modes)
        _atomic_write(out / "rl_modes.csv", lambda p: _write_csv(p, modes["modes"]))
    _atomic_write(out / "closed_loop.md", lambda p: p.write_text(table + "\n\n" + metric_legend() + "\n"))
    _atomic_write(out / "closed_loop.csv", lambda p: _write_csv(p, summary))
    _atomic_write(out / "episodes.csv", lambda p: _write_csv(p, results))
    plot_traces(out, cfg, [r.name for r in rows])
    return results


def _save_npz(path: Path, traces: dict[str, np.ndarray]) -> None:
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **traces)


def _write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    keys: list[str] = []
    for r in rows:
        keys.extend(k for k in r if k not in keys)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


# ------------------------------------------------------------------------------------------------------------------
# tables and figures
# ------------------------------------------------------------------------------------------------------------------
def summarise_rows(results: Sequence[dict[str, Any]], columns: Sequence[str] = TABLE_COLUMNS) -> list[dict[str, Any]]:
    """Mean and std over episodes per (row, session) and per row over all sessions ("all"), in row order."""
    order: list[str] = []
    for r in results:
        if r["row"] not in order:
            order.append(r["row"])
    sessions = sorted({r["session"] for r in results})
    out = []
    for name in order:
        for session in [*sessions, "all"]:
            sel = [r for r in results if r["row"] == name and (session == "all" or r["session"] == session)]
            if not sel or (session == "all" and len(sessions) == 1):
                continue
            entry: dict[str, Any] = {"row": name, "session": session, "episodes": len(sel)}
            for col in columns:
                v = np.array([float(r.get(col, np.nan)) for r in sel])
                v = v[np.isfinite(v)]
                entry[f"{col}_mean"] = float(v.mean()) if v.size else float("nan")
                entry[f"{col}_std"] = float(v.std()) if v.size else float("nan")
            nis = [r for r in sel if np.isfinite(float(r.get("nis_mean", np.nan)))]
            if nis:
                entry["nis_mean_in_interval"] = float(np.mean([r["nis_lo"] <= r["nis_mean"] <= r["nis_hi"]
                                                              for r in nis]))
            out.append(entry)
    return out


def _finite_mean(values: Sequence[float]) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def _rl_mode(row: str) -> str | None:
    """``rl:fdn-seed3`` -> ``fdn``; ``rl:my_run`` -> ``my_run``; a source row -> None."""
    if not row.startswith("rl:"):
        return None
    name = row[3:]
    head, sep, tail = name.rpartition("-seed")
    return head if sep and tail.isdigit() else name


def summarise_rl_modes(results: Sequence[dict[str, Any]],
                       columns: Sequence[str] = RL_MODE_COLUMNS) -> dict[str, Any]:
    """The ``rl:`` rows grouped by training mode (``rl:<mode>-seed<k>``, one row per training seed).

    Each seed's mean over its episodes (all sessions) is one sample; a mode's entry is the mean ± std over its seeds
    (the RL study's convention: training seeds, not episodes, are the unit). Where both a ``proprio`` and a
    ``sensor`` mode are present, ``closure[mode]`` is the share [%] of the proprio → sensor gap in mean return that
    each other mode closes, ``100 (R_mode − R_proprio) / (R_sensor − R_proprio)``.

    Returns:
        ``{"modes": [{"mode", "seeds", "episodes", "<col>_mean", "<col>_std", ...}], "gap": float,
        "closure": {mode: float}}``; ``gap`` is NaN and ``closure`` empty without both reference modes.
    """
    per_seed: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in results:
        mode = _rl_mode(str(r["row"]))
        if mode is not None:
            per_seed.setdefault(mode, {}).setdefault(str(r["row"]), []).append(r)
    modes = []
    for mode, seeds in per_seed.items():
        entry: dict[str, Any] = {"mode": mode, "seeds": len(seeds),
                                 "episodes": int(np.median([len(v) for v in seeds.values()]))}
        for col in columns:
            v = np.array([_finite_mean([float(r.get(col, np.nan)) for r in eps]) for eps in seeds.values()])
            v = v[np.isfinite(v)]
            entry[f"{col}_mean"] = float(v.mean()) if v.size else float("nan")
            entry[f"{col}_std"] = float(v.std()) if v.size else float("nan")  # population std, as the RL study
        modes.append(entry)
    by_mode = {e["mode"]: e for e in modes}
    gap, closure = float("nan"), {}
    if "proprio" in by_mode and "sensor" in by_mode and "return" in columns:
        low, high = by_mode["proprio"]["return_mean"], by_mode["sensor"]["return_mean"]
        gap = high - low
        if math.isfinite(gap) and gap != 0:
            closure = {m: 100.0 * (e["return_mean"] - low) / gap for m, e in by_mode.items()
                       if m not in ("proprio", "sensor")}
    for e in modes:
        e["gap_closed_pct"] = closure.get(e["mode"], float("nan"))
    return {"modes": modes, "gap": gap, "closure": closure}


def format_rl_modes(summary: dict[str, Any], columns: Sequence[str] = RL_MODE_COLUMNS) -> str:
    """Markdown table of :func:`summarise_rl_modes` (mean ± std over training seeds) and the gap line."""
    head = ("| RL mode | seeds | episodes per seed | " + " | ".join(_HEADERS.get(c, c) for c in columns)
            + " | gap closed [%] |")
    lines = [head, "|" + "---|" * (4 + len(columns))]
    for e in summary["modes"]:
        cells = [_cell(e[f"{c}_mean"], e[f"{c}_std"]) for c in columns]
        closed = f"{e['gap_closed_pct']:.0f}" if math.isfinite(e["gap_closed_pct"]) else "–"
        lines.append(f"| rl:{e['mode']} | {e['seeds']} | {e['episodes']} | " + " | ".join(cells) + f" | {closed} |")
    if math.isfinite(summary["gap"]):
        lines.append("")
        lines.append(f"RL modes: mean ± std over training seeds of each seed's mean over its episodes; return gap "
                     f"proprio → sensor {summary['gap']:.1f}; gap closed = 100 (R_mode − R_proprio) / gap.")
    return "\n".join(lines)


_HEADERS = {
    "rms_force_error_N": "RMS force err [N]", "max_abs_force_error_N": "max force err [N]",
    "time_over_limit_s": "over limit [s]", "removed_volume_cm3": "removed [cm³]",
    "rms_depth_error_mm": "RMS depth err [mm]", "nis_per_dof": "NIS/dof", "wall_per_sim": "wall/sim",
    "mean_force_error_N": "mean force err [N]", "estimate_bias_N": "estimate bias [N]", "return": "return",
}


def _cell(mean: float, std: float) -> str:
    if not math.isfinite(mean):
        return "–"
    digits = 3 if abs(mean) < 10 else 1
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def format_table(summary: Sequence[dict[str, Any]], columns: Sequence[str] = TABLE_COLUMNS) -> str:
    """Markdown table (mean ± std over episodes) of :func:`summarise_rows`."""
    head = "| row | session | episodes | " + " | ".join(_HEADERS.get(c, c) for c in columns) + " |"
    lines = [head, "|" + "---|" * (3 + len(columns))]
    for e in summary:
        cells = [_cell(e[f"{c}_mean"], e[f"{c}_std"]) for c in columns]
        lines.append(f"| {e['row']} | {e['session']} | {e['episodes']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def metric_legend(columns: Sequence[str] = TABLE_COLUMNS) -> str:
    """One line per metric: what it means and which direction is better."""
    desc = {**METRIC_DESCRIPTIONS, **_EXTRA_DESCRIPTIONS}
    parts = []
    for c in columns:
        unit, meaning, better = desc[c]
        parts.append(f"{_HEADERS.get(c, c)}: {meaning} ({better})")
    return "Metrics: " + "; ".join(parts) + ". Mean ± std over episodes."


def plot_traces(out: Path, cfg: ClosedLoopConfig, row_names: Sequence[str]) -> list[Path]:
    """One figure per session × figure episode: per row the true normal force, the row's estimate with its ±3σ
    band and the set-point. Returns the written paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for session in cfg.sessions:
        for k in range(min(cfg.figure_episodes, cfg.episodes)):
            seed = cfg.seed0 + k
            panels = []
            for name in row_names:
                p = out / "episodes" / f"{name.replace(':', '_')}__{session}__{seed}.npz"
                if p.is_file():
                    with np.load(p) as z:
                        panels.append((name, {key: z[key] for key in z.files}))
            if not panels:
                continue
            fig, axes = plt.subplots(len(panels), 1, figsize=(10, 1.9 * len(panels) + 0.6), sharex=True,
                                     squeeze=False)
            for ax, (name, tr) in zip(axes[:, 0], panels, strict=True):
                t = tr["t"]
                ax.plot(t, tr["normal_force"], color="0.2", lw=0.6, label="true normal force")
                est, std = tr["estimate"], tr["estimate_std"]
                if np.isfinite(est).any():
                    ax.plot(t, est, color="C0", lw=0.8, label="estimate")
                    ax.fill_between(t, est - 3 * std, est + 3 * std, color="C0", alpha=0.2, lw=0, label="±3σ")
                ax.plot(t, tr["setpoint"], "--", color="C3", lw=1.0, label="set-point")
                ax.set_ylabel(f"{name}\nN")
                ax.set_ylim(-50, 1.6 * float(np.nanmax(tr["setpoint"])) + 100)
            axes[0, 0].legend(loc="upper right", ncol=4, fontsize=7)
            axes[-1, 0].set_xlabel("t [s]")
            fig.suptitle(f"closed loop, {session} seed {seed}: normal force, estimate ± 3σ, set-point", fontsize=9)
            fig.tight_layout()
            path = out / "figures" / f"force_traces_{session}_{seed}.png"
            path.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)
    return written
