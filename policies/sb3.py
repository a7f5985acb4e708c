"""Stable-Baselines3 agents on the fdn_env envs: train, save, load, evaluate, plot (``fdn train-policy`` /
``fdn eval-policy``).

A run directory holds everything needed to evaluate or resume it:

=========================  ======================================================================================
file                       content
=========================  ======================================================================================
``run.json``               algo, obs mode, env id and kwargs, steps, seed, the hyperparameters used, the teacher
                           curriculum (teacher, until, schedule, the student's std, the learning-rate factor after
                           the hand-over) and whether the policy sees ``wrench_std``, wall time, env steps/s, and
                           the whole simulator setting the run trained in (``sim_config_resolved``: every
                           ``SimConfig`` field, defaults included, so a later change of a default does not change
                           what the run is evaluated on; :func:`run_env_kwargs`) and, for an FDN-observing run,
                           the digest of its forecaster's weights (``forecaster_sha256``; :func:`run_source_kwargs`);
                           the source tree's version and the machine and package versions it ran on (``code``,
                           ``runtime``: :mod:`estimator.provenance`)
``model.zip``              the final SB3 model (``PPO.load`` / ``SAC.load``)
``vecnormalize.pkl``       the observation/reward normaliser (``VecNormalize.load``)
``best/best_model.zip``    the best model of the periodic evaluation (``EvalCallback``)
``eval/evaluations.npz``   the periodic evaluation returns (``EvalCallback``)
``monitor/*.monitor.csv``  per-episode training returns and lengths (``Monitor``)
``tb/``                    TensorBoard logs (when ``tensorboard`` is installed)
``learning_curve.png``     training (rolling mean) and evaluation return against env steps
``eval.md`` / ``eval.csv`` the seeded evaluation table of ``fdn eval-policy`` (:mod:`policies.force_eval`)
``eval_on_<source>.*``     the same table with another wrench source in place of the run's own (``--source``)
=========================  ======================================================================================

Observation modes (``obs``):

* ``"proprio"`` — the env's own observation (q, q̇, Δp, task state; no wrench);
* ``"sensor"``, ``"delayed"``, ``"fdn"`` — the env plus a wrench estimate from the wrench source of that name
  (``estimator.sources.make_source``), added by ``fdn_env.wrappers.VecWrenchObservation`` with one batched source
  call per vectorised step (see :func:`wrap_wrench`). The source's offset window is the env's static phase.

Deploy-time substitution (``fdn eval-policy DIR --source fdn``): a policy trained on one wrench source runs on
another with the same observation layout — e.g. trained in simulation on the privileged sensor, run without it on
the FDN estimate. A policy trained on a deterministic source (``sensor``, ``delayed``: ``wrench_std`` always 0) is
given ``wrench_std`` = 0 from the substitute too: it has never seen a std, and its normaliser would blow any up.
A run trained with ``wrench_std=False`` (``--no-wrench-std``) gets ``wrench_std`` = 0 in training and in every
evaluation, on its own source or another. A teacher run with ``student_std="zero"`` (``--student-std zero``) is
trained in that deploy convention: the teacher's own std in its episodes, 0 in the student's, and 0 in every
evaluation.

Hyperparameters are RL-Zoo-style YAML files keyed by env id (``configs/policy/ppo.yaml``, ``sac.yaml``; the same
files work with ``python -m rl_zoo3.train --conf-file``): ``n_envs``, ``n_timesteps``, ``policy``, ``normalize``
(bool, dict, or a ``"dict(...)"`` string), ``policy_kwargs`` (a ``"dict(...)"`` string; ``nn.<Activation>``
allowed), ``lin_<x>`` learning-rate schedules, and any algorithm keyword.
"""

from __future__ import annotations

import ast
import functools
import json
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from configs import load_yaml  # noqa: E402
from estimator.provenance import code_version, runtime  # noqa: E402

__all__ = [
    "ALGOS",
    "DETERMINISTIC_SOURCES",
    "DEFAULT_ENV_ID",
    "HandoverLearningRate",
    "OBS_MODES",
    "RunConfig",
    "STUDENT_STD_MODES",
    "eval_table_name",
    "evaluate_run",
    "load_hyperparams",
    "load_run",
    "make_vec_env",
    "plot_learning_curves",
    "policy_vec_env",
    "train_policy",
    "wrap_wrench",
]

ALGOS = ("ppo", "sac")
OBS_MODES = ("proprio", "sensor", "delayed", "fdn", "fused", "observer")
DEFAULT_ENV_ID = "fdn_env/ForceGrinding-v0"
#: first seed of the evaluation episodes (disjoint from the training envs' seeds)
EVAL_SEED_BASE = 1_000_000


def _algo_class(algo: str) -> Any:
    from stable_baselines3 import PPO, SAC

    classes = {"ppo": PPO, "sac": SAC}
    if algo not in classes:
        raise ValueError(f"unknown algo {algo!r}; choose one of {ALGOS}")
    return classes[algo]


# ---------------------------------------------------------------------------------------------------- hyperparams
def _eval_expression(text: str, where: str) -> Any:
    """Evaluate a RL-Zoo hyperparameter expression such as ``dict(net_arch=[64, 64], activation_fn=nn.Tanh)``.

    Only literals, ``dict(...)`` calls and ``nn.<name>`` attributes of ``torch.nn`` are allowed.
    """
    import torch.nn as nn

    tree = ast.parse(text, mode="eval")
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name) and node.func.id == "dict"):
            raise ValueError(f"{where}: only dict(...) calls are allowed in {text!r}")
        if isinstance(node, ast.Name) and node.id not in ("dict", "nn", "True", "False", "None"):
            raise ValueError(f"{where}: unknown name {node.id!r} in {text!r}")
        if isinstance(node, ast.Attribute) and not (isinstance(node.value, ast.Name) and node.value.id == "nn"):
            raise ValueError(f"{where}: only nn.<name> attributes are allowed in {text!r}")
    return eval(compile(tree, where, "eval"), {"__builtins__": {}}, {"dict": dict, "nn": nn})  # noqa: S307


def _linear_schedule(initial: float) -> Callable[[float], float]:
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def load_hyperparams(algo: str, env_id: str = DEFAULT_ENV_ID, path: str | Path | None = None) -> dict[str, Any]:
    """The raw hyperparameter mapping of ``env_id`` in ``path`` (default: the shipped ``configs/policy/<algo>.yaml``).

    Raises:
        KeyError: the file has no entry for ``env_id`` (the message lists the ones it has).
    """
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose one of {ALGOS}")
    source = path if path is not None else f"policy/{algo}.yaml"
    table = load_yaml(source)
    if env_id not in table:
        raise KeyError(f"{source}: no hyperparameters for {env_id!r}; it has {sorted(table)}")
    return dict(table[env_id])


def _split_hyperparams(hp: dict[str, Any], where: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(special keys, algorithm kwargs) with the RL-Zoo conventions resolved."""
    hp = dict(hp)
    special: dict[str, Any] = {
        "n_envs": int(hp.pop("n_envs", 1)),
        "n_timesteps": int(float(hp.pop("n_timesteps", 100_000))),
        "policy": hp.pop("policy", "MultiInputPolicy"),
    }
    normalize = hp.pop("normalize", False)
    if isinstance(normalize, str):
        normalize = _eval_expression(normalize, f"{where}: normalize")
    if normalize is True:
        normalize = {}
    special["normalize"] = normalize if isinstance(normalize, dict) else None
    for key in ("env_wrapper", "vec_env_wrapper", "frame_stack", "callback"):
        if key in hp:
            raise ValueError(f"{where}: {key!r} is an rl_zoo3-only key; fdn train-policy does not read it")
    if isinstance(hp.get("policy_kwargs"), str):
        hp["policy_kwargs"] = _eval_expression(hp["policy_kwargs"], f"{where}: policy_kwargs")
    for key in ("learning_rate", "clip_range"):
        value = hp.get(key)
        if isinstance(value, str) and value.startswith("lin_"):
            hp[key] = _linear_schedule(float(value[4:]))
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    return special, hp


# ---------------------------------------------------------------------------------------------------- envs
def _env_static_seconds(env_id: str, env_kwargs: dict[str, Any]) -> float:
    from fdn_env.registration import env_defaults

    try:
        defaults, _ = env_defaults(env_id)
    except KeyError:
        defaults = {}
    return float({**defaults, **env_kwargs}.get("static_seconds", 3.0))


def wrap_wrench(venv: Any, obs: str, env_id: str, env_kwargs: dict[str, Any],
                source_kwargs: dict[str, Any] | None = None, horizons_s: tuple[float, ...] = (0.1,),
                source: str | None = None) -> Any:
    """Add the wrench estimate of source ``obs`` ("sensor" | "delayed" | "fdn" | "fused" | "observer") to every
    observation of ``venv``.

    Uses ``fdn_env.wrappers.VecWrenchObservation`` (one batched source call per step; ``wrench_mean``,
    ``wrench_std`` at ``horizons_s`` and ``wrench_valid`` keys). ``source_kwargs`` go to
    ``estimator.sources.make_source`` (e.g. ``{"forecaster": "DIR"}`` for an FDN checkpoint other than the shipped
    default); the source's offset window ``static_s`` defaults to the env's static phase (``static_seconds``), so
    it never averages a contact force. The model-observer sources ("fused", "observer") get the settings of the
    env's pressure signal (:func:`policies.pressure_signal.source_defaults`) unless ``source_kwargs`` says otherwise.
    ``source`` builds another registered source than ``obs`` names (the training curriculum: "curriculum").
    """
    if obs not in OBS_MODES or obs == "proprio":
        raise ValueError(f"wrap_wrench: obs must be one of {OBS_MODES[1:]}, got {obs!r}")
    try:
        from fdn_env.wrappers import VecWrenchObservation
    except ImportError as exc:  # the wrappers module (issue 8, contract §1/§2) is not in this build
        raise RuntimeError(f"--obs {obs} needs fdn_env.wrappers.VecWrenchObservation, which is not available "
                           f"({exc}); use --obs proprio") from exc
    from policies.pressure_signal import env_actuation_signal, source_defaults

    # obs's pressure-signal defaults configure obs's own source; a source built in its place (the curriculum)
    # carries its parts' defaults in source_kwargs
    defaults = source_defaults(obs, env_actuation_signal(env_kwargs)) if source is None else {}
    kw = {"static_s": _env_static_seconds(env_id, env_kwargs), **defaults, **dict(source_kwargs or {})}
    return VecWrenchObservation(venv, source or obs, horizons_s=horizons_s, source_kwargs=kw)


def _make_env(env_id: str, env_kwargs: dict[str, Any]) -> Any:
    """``gym.make(env_id, **env_kwargs)`` after registering the package's envs (also in a SubprocVecEnv worker)."""
    import gymnasium as gym

    import fdn_env  # noqa: F401  (registers the envs)

    return gym.make(env_id, **env_kwargs)


def make_vec_env(
    env_id: str,
    obs: str,
    n_envs: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    vec_env: str = "subproc",
    monitor_dir: str | Path | None = None,
    source_kwargs: dict[str, Any] | None = None,
    source: str | None = None,
    wrench_std: bool = True,
) -> Any:
    """``n_envs`` Monitor-wrapped copies of ``env_id`` (seeds ``seed + i``) in a SubprocVecEnv (``vec_env="subproc"``,
    with more than one env) or a DummyVecEnv, with the wrench observation of ``obs`` added (:func:`wrap_wrench`;
    ``source`` overrides the source it is built from; ``wrench_std=False`` holds the ``wrench_std`` key at 0, so a
    policy never sees the source's uncertainty)."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if obs not in OBS_MODES:
        raise ValueError(f"unknown obs mode {obs!r}; choose one of {OBS_MODES}")
    if vec_env not in ("subproc", "dummy"):
        raise ValueError(f"vec_env must be 'subproc' or 'dummy', got {vec_env!r}")
    env_kwargs = dict(env_kwargs or {})
    cls = SubprocVecEnv if (vec_env == "subproc" and n_envs > 1) else DummyVecEnv
    venv = sb3_make_vec_env(functools.partial(_make_env, env_id, env_kwargs), n_envs=n_envs, seed=seed,
                            vec_env_cls=cls, monitor_dir=None if monitor_dir is None else str(monitor_dir))
    if obs != "proprio":
        venv = wrap_wrench(venv, obs, env_id, env_kwargs, source_kwargs, source=source)
        if not wrench_std:
            venv = _zero_wrench_std(venv)
    return venv


# ---------------------------------------------------------------------------------------------------- runs
@dataclass
class RunConfig:
    """What ``run.json`` records about a training run (see the module docstring)."""

    algo: str
    obs: str
    env_id: str
    steps: int
    seed: int
    n_envs: int
    vec_env: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    source_kwargs: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    hyperparams_file: str | None = None
    wall_s: float = 0.0
    steps_per_s: float = 0.0
    finished: bool = False
    teacher: str | None = None
    teacher_until: float = 0.0
    teacher_schedule: str = "linear"
    wrench_std: bool = True
    student_std: str = "own"
    handover_lr: float = 1.0
    sim_config_resolved: dict[str, Any] | None = None
    forecaster_sha256: str | None = None
    code: dict[str, Any] | None = None
    runtime: dict[str, Any] | None = None


def run_forecaster(obs: str, source_kwargs: dict[str, Any] | None) -> Any:
    """The FDN checkpoint (name, directory or object) the wrench source of ``obs`` built with ``source_kwargs``
    runs: ``forecaster`` ("default" when absent) for ``"fdn"`` and for a ``"fused"`` source on an FDN primary
    (given directly or in its ``primary_kwargs``); None for every other source."""
    kw = dict(source_kwargs or {})
    if obs == "fdn":
        return kw.get("forecaster", "default")
    if obs == "fused" and kw.get("primary", "fdn") == "fdn":
        return kw.get("forecaster", dict(kw.get("primary_kwargs") or {}).get("forecaster", "default"))
    return None


def forecaster_digest(forecaster: Any) -> str | None:
    """The sha256 of the weights of a checkpoint name (``"default"``) or directory, as its ``checkpoint.json``
    records it (``estimator.checkpoint`` verifies the file against it on every load); None for an in-memory
    forecaster, None, or a directory that is not a checkpoint.

    Raises:
        FileNotFoundError: a shipped name whose checkpoint is not installed.
    """
    if not isinstance(forecaster, (str, os.PathLike)):
        return None
    from estimator.checkpoint import WEIGHTS_FILE, CheckpointError, read_checkpoint_json

    try:
        return str(read_checkpoint_json(forecaster)["files"][WEIGHTS_FILE]["sha256"])
    except (CheckpointError, KeyError, TypeError):
        return None


def run_source_kwargs(config: RunConfig) -> dict[str, Any]:
    """The wrench-source kwargs that rebuild a run's own source: its ``source_kwargs``, with the forecaster it
    trained with. A run names its checkpoint (``"default"``, a directory) and records the weights' digest; when the
    name now holds other weights (a new shipped estimator), the shipped checkpoint whose weights match is used
    instead (e.g. ``"previous"``), and where none does a warning says the run is evaluated on other weights."""
    kw = dict(config.source_kwargs)
    recorded = config.forecaster_sha256
    name = run_forecaster(config.obs, kw)
    if recorded is None or name is None or forecaster_digest(name) == recorded:
        return kw
    from estimator.weights import CHECKPOINT_NAMES

    for shipped in CHECKPOINT_NAMES:
        try:
            if forecaster_digest(shipped) == recorded:
                if "forecaster" not in kw and "forecaster" in dict(kw.get("primary_kwargs") or {}):
                    return {**kw, "primary_kwargs": {**kw["primary_kwargs"], "forecaster": shipped}}
                return {**kw, "forecaster": shipped}
        except FileNotFoundError:
            continue
    warnings.warn(f"this {config.obs} run trained with forecaster {name!r} whose weights had sha256 {recorded[:12]}…; "
                  f"{name!r} now holds other weights and no shipped checkpoint matches, so it is evaluated on "
                  "today's", stacklevel=2)
    return kw


def resolved_sim_config(env_kwargs: dict[str, Any] | None) -> Any:
    """The ``fdn_env.sim.SimConfig`` that ``gym.make(..., **env_kwargs)`` builds: its ``sim_config`` overrides on
    today's defaults."""
    from fdn_env.sim import SimConfig

    return SimConfig.from_any(dict(env_kwargs or {}).get("sim_config"))


def run_sim_config(config: RunConfig | dict[str, Any]) -> Any:
    """The ``SimConfig`` a run trained in (``config``: its :class:`RunConfig` or the ``run.json`` mapping): its
    recorded ``sim_config_resolved`` (runs since session 19), else its overrides on today's defaults (older runs
    recorded only the overrides)."""
    from fdn_env.sim import SimConfig

    record = vars(config) if isinstance(config, RunConfig) else config
    if record.get("sim_config_resolved") is not None:
        return SimConfig.from_any(dict(record["sim_config_resolved"]))
    return resolved_sim_config(record.get("env_kwargs"))


def sim_config_differences(a: Any, b: Any) -> list[str]:
    """The fields in which two ``SimConfig`` differ, as ``"field: a -> b"`` (``geometry.<name>`` for its parts)."""

    def flat(cfg: Any) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in asdict(cfg).items():
            if isinstance(value, dict):
                out.update({f"{key}.{k}": v for k, v in value.items()})
            else:
                out[key] = value
        return out

    fa, fb = flat(a), flat(b)
    return [f"{k}: {fa.get(k)!r} -> {fb.get(k)!r}" for k in sorted(set(fa) | set(fb)) if fa.get(k) != fb.get(k)]


def run_env_kwargs(config: RunConfig) -> dict[str, Any]:
    """``gym.make`` kwargs that rebuild a run's env: its ``env_kwargs`` with ``sim_config`` pinned to the whole
    recorded setting (:func:`run_sim_config`) when that differs from what the overrides give today — a default
    changed since the run trained — so evaluations, re-evaluations and deployments see the plant it learned on."""
    env_kwargs = dict(config.env_kwargs)
    if config.sim_config_resolved is not None and run_sim_config(config) != resolved_sim_config(env_kwargs):
        env_kwargs["sim_config"] = dict(config.sim_config_resolved)
    return env_kwargs


#: the std a teacher run serves in the student's episodes: "own" (the student's) or "zero" (the deploy convention
#: of a policy trained on a deterministic source, :data:`DETERMINISTIC_SOURCES`)
STUDENT_STD_MODES = ("own", "zero")


class HandoverLearningRate:
    """An SB3 schedule (``progress_remaining`` -> learning rate): ``base`` (a float or a schedule), times ``factor``
    once ``until`` of the training steps are done (the teacher's hand-over), so the policy the teacher trained is
    fine-tuned on the student's estimate in smaller steps."""

    def __init__(self, base: float | Callable[[float], float], until: float, factor: float) -> None:
        self.base, self.until, self.factor = base, float(until), float(factor)

    def __call__(self, progress_remaining: float) -> float:
        value = float(self.base(progress_remaining)) if callable(self.base) else float(self.base)
        return value * (self.factor if 1.0 - float(progress_remaining) >= self.until else 1.0)


def _evaluated_with_std(config: RunConfig) -> bool:
    """Whether the run's policy is shown its own source's ``wrench_std`` in evaluation (not with ``wrench_std``
    False, nor when it was fine-tuned with a zero student std)."""
    return config.wrench_std and config.student_std == "own"


def load_run(run_dir: str | Path) -> RunConfig:
    """The :class:`RunConfig` of ``run_dir`` (its ``run.json``)."""
    path = Path(run_dir) / "run.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not a training run directory (no run.json); train with fdn train-policy")
    return RunConfig(**json.loads(path.read_text(encoding="utf-8")))


def _tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def _progress_bar_available() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


def train_policy(
    algo: str,
    obs: str,
    steps: int | None,
    seed: int,
    out: str | Path,
    env_id: str = DEFAULT_ENV_ID,
    env_kwargs: dict[str, Any] | None = None,
    hyperparams_file: str | Path | None = None,
    n_envs: int | None = None,
    vec_env: str = "subproc",
    eval_freq: int = 20_000,
    n_eval_episodes: int = 5,
    progress_bar: bool = True,
    source_kwargs: dict[str, Any] | None = None,
    verbose: int = 0,
    teacher: str | None = None,
    teacher_until: float = 0.5,
    teacher_schedule: str = "linear",
    wrench_std: bool = True,
    student_std: str = "own",
    handover_lr: float = 1.0,
) -> RunConfig:
    """Train ``algo`` on ``env_id`` with observation mode ``obs`` for ``steps`` env steps; write the run to ``out``.

    Args:
        algo: "ppo" or "sac".  obs: an :data:`OBS_MODES` entry.
        steps: total env steps (None = the YAML's ``n_timesteps``).  seed: training seed (envs get seed + i).
        out: run directory (created; see the module docstring for its files).
        env_id, env_kwargs: the env and its constructor overrides.
        hyperparams_file: an RL-Zoo-style YAML (default: the shipped ``configs/policy/<algo>.yaml``).
        n_envs: overrides the YAML's ``n_envs``.  vec_env: "subproc" or "dummy".
        eval_freq: env steps between ``EvalCallback`` evaluations (``n_eval_episodes`` each, on a separate env).
        progress_bar: show SB3's progress bar (needs ``tqdm`` and ``rich``).
        source_kwargs: keyword arguments of the wrench source (``estimator.sources.make_source``).
        teacher: a privileged source (e.g. "sensor") that the training envs serve instead of ``obs``'s in a share of
            the episodes falling from 1 at the start to 0 at ``teacher_until`` of ``steps``
            (:mod:`policies.teacher_curriculum`); the evaluation envs, the saved policy and ``fdn eval-policy`` use
            ``obs`` alone.
        teacher_schedule: "linear" (the share falls linearly to 0 at ``teacher_until``) or "step" (the teacher
            serves every episode up to ``teacher_until``, the student every one after: a hard hand-over).
        wrench_std: False holds the observation's ``wrench_std`` at 0 in training and in every later evaluation of
            the run (the policy acts on the wrench mean alone, as a sensor-trained policy does).
        student_std: with a teacher, "zero" serves ``wrench_std`` = 0 in the student's episodes and in every
            evaluation, and the teacher's own std in its episodes (the deploy convention of a sensor-trained policy
            run on the estimate; :data:`STUDENT_STD_MODES`) ["own": the student's std in every episode].
        handover_lr: with a teacher, the factor on the learning rate once ``teacher_until`` of the steps are done
            (:class:`HandoverLearningRate`) [1.0].

    Returns:
        the :class:`RunConfig` written to ``run.json`` (with wall time and env steps/s).
    """
    import torch
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(env_kwargs or {})
    where = str(hyperparams_file or f"configs/policy/{algo}.yaml")
    raw = load_hyperparams(algo, env_id, hyperparams_file)
    special, algo_kwargs = _split_hyperparams(raw, where)
    n_envs = int(n_envs or special["n_envs"])
    steps = int(steps if steps is not None else special["n_timesteps"])
    if steps <= 0 or n_envs <= 0:
        raise ValueError(f"train_policy: steps and n_envs must be > 0, got {steps}, {n_envs}")
    if teacher is not None:
        if obs == "proprio" or obs not in OBS_MODES or teacher not in OBS_MODES[1:] or teacher == obs:
            raise ValueError(f"train_policy: a teacher needs a wrench obs mode and another wrench source, got obs "
                             f"{obs!r}, teacher {teacher!r}")
        if not 0.0 < float(teacher_until) <= 1.0:
            raise ValueError(f"train_policy: teacher_until must be a fraction of the steps in (0, 1], got "
                             f"{teacher_until!r}")
        from policies.teacher_curriculum import SCHEDULES

        if teacher_schedule not in SCHEDULES:
            raise ValueError(f"train_policy: teacher_schedule must be one of {SCHEDULES}, got {teacher_schedule!r}")
    if not wrench_std and obs == "proprio":
        raise ValueError("train_policy: wrench_std=False needs a wrench obs mode (proprio has no wrench_std)")
    if student_std not in STUDENT_STD_MODES:
        raise ValueError(f"train_policy: student_std must be one of {STUDENT_STD_MODES}, got {student_std!r}")
    if student_std == "zero" and (teacher is None or not wrench_std):
        raise ValueError("train_policy: student_std='zero' needs a teacher and the std channel (wrench_std=True): "
                         "it serves the teacher's std in the teacher's episodes and 0 in the student's")
    if not (np.isfinite(handover_lr) and handover_lr > 0):
        raise ValueError(f"train_policy: handover_lr must be a finite factor > 0, got {handover_lr!r}")
    if handover_lr != 1.0 and teacher is None:
        raise ValueError("train_policy: handover_lr scales the learning rate after a teacher's hand-over; it needs "
                         "a teacher")
    config = RunConfig(algo, obs, env_id, steps, int(seed), n_envs, vec_env, env_kwargs, dict(source_kwargs or {}),
                       raw, None if hyperparams_file is None else str(hyperparams_file), teacher=teacher,
                       teacher_until=float(teacher_until) if teacher else 0.0,
                       teacher_schedule=str(teacher_schedule) if teacher else "linear", wrench_std=bool(wrench_std),
                       student_std=str(student_std), handover_lr=float(handover_lr),
                       sim_config_resolved=asdict(resolved_sim_config(env_kwargs)),
                       forecaster_sha256=forecaster_digest(run_forecaster(obs, source_kwargs)),
                       code=code_version(), runtime=runtime())
    if teacher is None:
        venv = make_vec_env(env_id, obs, n_envs, seed, env_kwargs, vec_env, out / "monitor", source_kwargs,
                            wrench_std=wrench_std)
    else:
        from policies.pressure_signal import env_actuation_signal, source_defaults

        curriculum = {"student": obs, "teacher": teacher, "seed": int(seed),
                      "student_kwargs": {**source_defaults(obs, env_actuation_signal(env_kwargs)),
                                         **dict(source_kwargs or {})},
                      "teacher_kwargs": source_defaults(teacher, env_actuation_signal(env_kwargs)),
                      # no std channel or a zero student std: the student skips the teacher's episodes
                      "std_mode": "drawn" if not wrench_std else ("teacher" if student_std == "zero" else "student")}
        venv = make_vec_env(env_id, obs, n_envs, seed, env_kwargs, vec_env, out / "monitor", curriculum,
                            source="curriculum", wrench_std=wrench_std)
    eval_env = make_vec_env(env_id, obs, 1, EVAL_SEED_BASE + int(seed), env_kwargs, "dummy", None, source_kwargs,
                            wrench_std=_evaluated_with_std(config))
    if handover_lr != 1.0:
        base = algo_kwargs.get("learning_rate", 3e-4)  # SB3's default for PPO and SAC
        algo_kwargs["learning_rate"] = HandoverLearningRate(base, teacher_until, handover_lr)
    if special["normalize"] is not None:
        norm = {"gamma": algo_kwargs.get("gamma", 0.99), **special["normalize"]}
        venv = VecNormalize(venv, **norm)
        eval_env = VecNormalize(eval_env, training=False, norm_obs=norm.get("norm_obs", True), norm_reward=False,
                                clip_obs=norm.get("clip_obs", 10.0))
    callback = EvalCallback(eval_env, n_eval_episodes=n_eval_episodes, eval_freq=max(eval_freq // n_envs, 1),
                            log_path=str(out / "eval"), best_model_save_path=str(out / "best"), deterministic=True,
                            verbose=verbose)
    if teacher is not None:
        from stable_baselines3.common.callbacks import CallbackList

        from policies.teacher_curriculum import TeacherShareSchedule, find_curriculum_source

        schedule = TeacherShareSchedule(find_curriculum_source(venv), steps, teacher_until, teacher_schedule)
        callback = CallbackList([schedule, callback])
    tb = str(out / "tb") if _tensorboard_available() else None
    model = _algo_class(algo)(special["policy"], venv, seed=int(seed), tensorboard_log=tb, device="cpu",
                              verbose=verbose, **algo_kwargs)
    t0 = time.perf_counter()
    try:
        model.learn(steps, callback=callback, progress_bar=progress_bar and _progress_bar_available(),
                    tb_log_name=f"{algo}_{obs}_seed{seed}")
        config.wall_s = time.perf_counter() - t0
        config.steps_per_s = model.num_timesteps / config.wall_s if config.wall_s > 0 else 0.0
        model.save(str(out / "model.zip"))
        if isinstance(venv, VecNormalize):
            venv.save(str(out / "vecnormalize.pkl"))
        config.finished = True
        (out / "run.json").write_text(json.dumps(asdict(config), indent=2, default=str) + "\n", encoding="utf-8")
        plot_learning_curves({f"{algo} {obs}": [out]}, out / "learning_curve.png")
    finally:
        venv.close()
        eval_env.close()
    return config


def _zero_wrench_std(venv: Any) -> Any:
    """``venv`` with ``wrench_std`` set to 0 in every observation (terminal ones included): what a policy trained on
    a deterministic source saw (:data:`DETERMINISTIC_SOURCES`)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ZeroWrenchStd(VecEnvWrapper):
        def reset(self):
            return _zero_std(self.venv.reset())

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            for info in infos:
                if "terminal_observation" in info:
                    info["terminal_observation"] = _zero_std(info["terminal_observation"])
            return _zero_std(obs), rewards, dones, infos

    return ZeroWrenchStd(venv)


def _zero_std(obs: dict) -> dict:
    obs = dict(obs)
    obs["wrench_std"] = np.zeros_like(obs["wrench_std"])
    return obs


def policy_vec_env(run_dir: str | Path, seed: int = EVAL_SEED_BASE, env_kwargs: dict[str, Any] | None = None,
                   source: str | None = None, source_kwargs: dict[str, Any] | None = None) -> Any:
    """A one-env DummyVecEnv that shows the policy of ``run_dir`` what it was trained on: the run's env (its
    constructor kwargs, updated by ``env_kwargs``; env seed ``seed``), its wrench source (or ``source``, deploy-time
    substitution, built with ``source_kwargs``), a zero ``wrench_std`` where the run never saw one (``wrench_std``
    False, ``student_std`` "zero", or a deterministic source run on another), and the run's frozen observation
    normaliser."""
    from stable_baselines3.common.vec_env import VecNormalize

    run_dir = Path(run_dir)
    config = load_run(run_dir)
    obs = source or config.obs
    # a run without the std channel, one fine-tuned with a zero student std, or one trained on a deterministic source
    # and run on another, gets std 0
    zero_std = not _evaluated_with_std(config) or (source is not None and config.obs in DETERMINISTIC_SOURCES)
    kwargs = {**run_env_kwargs(config), **dict(env_kwargs or {})}
    venv = make_vec_env(config.env_id, obs, 1, seed, kwargs, "dummy", None,
                        run_source_kwargs(config) if source is None else dict(source_kwargs or {}),
                        wrench_std=not zero_std)
    norm_path = run_dir / "vecnormalize.pkl"
    if norm_path.is_file():
        venv = VecNormalize.load(str(norm_path), venv)
        venv.training = False
        venv.norm_reward = False
    return venv


#: wrench sources whose ``wrench_std`` is always 0: a policy trained on one gets a zero std from any substitute
DETERMINISTIC_SOURCES = ("sensor", "delayed")


def eval_table_name(best: bool = False, source: str | None = None) -> str:
    """Stem of the evaluation table ``evaluate_run`` writes: ``eval``, ``eval_best``, ``eval_on_<source>``..."""
    return ("eval_best" if best else "eval") + (f"_on_{source}" if source else "")


def evaluate_run(run_dir: str | Path, episodes: int = 10, seed: int = EVAL_SEED_BASE, best: bool = False,
                 deterministic: bool = True, write: bool = True, source: str | None = None,
                 source_kwargs: dict[str, Any] | None = None) -> list[dict[str, float]]:
    """Evaluate the model of ``run_dir`` on ``episodes`` seeded episodes (seeds ``seed .. seed + episodes - 1``).

    Writes ``eval.md`` / ``eval.csv`` (:func:`policies.force_eval.write_table`) and ``learning_curve.png`` into
    ``run_dir`` when ``write``; returns the rows. ``best`` evaluates ``best/best_model.zip`` instead of the final
    model. ``source`` (an :data:`OBS_MODES` wrench mode) runs the policy on that wrench source instead of the one
    it was trained on (deploy-time substitution, module docstring), built with ``source_kwargs`` (e.g. its FDN
    checkpoint); the table is then ``eval_on_<source>``.
    """
    from policies.force_eval import evaluate_episodes, write_table

    run_dir = Path(run_dir)
    config = load_run(run_dir)
    if source is not None:
        if source not in OBS_MODES[1:]:
            raise ValueError(f"evaluate_run: source must be one of {OBS_MODES[1:]}, got {source!r}")
        if config.obs == "proprio":
            raise ValueError(f"{run_dir}: trained with --obs proprio (no wrench observation), so there is no "
                             f"wrench source to replace with {source!r}")
        if source == config.obs:
            raise ValueError(f"{run_dir}: trained on the {source!r} source already; leave the source out")
    model_path = run_dir / ("best/best_model.zip" if best else "model.zip")
    if not model_path.is_file():
        raise FileNotFoundError(f"{model_path}: no saved model (did the training finish?)")
    venv = policy_vec_env(run_dir, source=source, source_kwargs=source_kwargs)
    try:
        model = _algo_class(config.algo).load(str(model_path), device="cpu")
        rows = evaluate_episodes(venv, model, [seed + i for i in range(episodes)], deterministic=deterministic)
    finally:
        venv.close()
    if write:
        write_table(rows, run_dir, eval_table_name(best, source))
        plot_learning_curves({f"{config.algo} {config.obs}": [run_dir]}, run_dir / "learning_curve.png")
    return rows


# ---------------------------------------------------------------------------------------------------- curves
def _training_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(cumulative env steps, episode return) of the run's Monitor files, in time order."""
    import csv

    rows = []
    for path in sorted((run_dir / "monitor").glob("*.monitor.csv")):
        with path.open(encoding="utf-8") as fh:
            next(fh)  # the JSON header line
            rows += [(float(r["t"]), float(r["r"]), int(r["l"])) for r in csv.DictReader(fh)]
    if not rows:
        return np.zeros(0), np.zeros(0)
    rows.sort()
    lengths = np.array([r[2] for r in rows])
    return np.cumsum(lengths).astype(np.float64), np.array([r[1] for r in rows])


def _eval_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    path = run_dir / "eval" / "evaluations.npz"
    if not path.is_file():
        return np.zeros(0), np.zeros(0)
    data = np.load(path)
    return data["timesteps"].astype(np.float64), data["results"].mean(axis=1)


def plot_learning_curves(groups: dict[str, list[str | Path]], path: str | Path, window: int = 20) -> Path:
    """Learning curves: per group (label -> run dirs), the evaluation return (mean over runs, band = min..max) and
    the training episode return (trailing mean over ``window`` episodes, mean over runs), against env steps;
    saved as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_eval, ax_train) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for i, (label, dirs) in enumerate(groups.items()):
        color = f"C{i}"
        evals = [_eval_curve(Path(d)) for d in dirs]
        evals = [e for e in evals if e[0].size]
        if evals:
            n = min(e[0].size for e in evals)
            x = evals[0][0][:n]
            ys = np.stack([e[1][:n] for e in evals])
            ax_eval.plot(x, ys.mean(axis=0), color=color, label=f"{label} (n={len(evals)})")
            if len(evals) > 1:
                ax_eval.fill_between(x, ys.min(axis=0), ys.max(axis=0), color=color, alpha=0.2)
        trains = [_training_curve(Path(d)) for d in dirs]
        trains = [t for t in trains if t[0].size]
        if trains:
            grid = np.linspace(max(t[0][0] for t in trains), min(t[0][-1] for t in trains), 100)
            ys = []
            for x, y in trains:
                csum = np.concatenate(([0.0], np.cumsum(y)))
                idx = np.arange(1, y.size + 1)
                start = np.maximum(idx - window, 0)
                trailing = (csum[idx] - csum[start]) / (idx - start)  # mean of the last `window` episodes
                ys.append(np.interp(grid, x, trailing))
            ax_train.plot(grid, np.mean(ys, axis=0), color=color, label=f"{label} (n={len(trains)})")
    for ax, title in ((ax_eval, "evaluation return (deterministic)"), (ax_train, "training episode return")):
        ax.set_xlabel("env steps")
        ax.set_ylabel("return (higher is better)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        if ax.has_data():
            ax.legend(fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

