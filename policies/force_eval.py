"""Seeded evaluation of any policy on the constant-force task, and the table it produces.

:func:`evaluate_episodes` runs one episode per seed on a **single-env** SB3 ``VecEnv`` (normalised or not) with any
object that has SB3's ``predict`` (an SB3 model, :mod:`policies.scripted_force`, the impedance controller), and
returns one row per episode: ``seed``, ``return`` (the sum of the env's reward terms, un-normalised), the force
metrics of contract §5 (``rms_force_error_N`` in contact, ``max_abs_force_error_N``, ``time_over_limit_s``,
``removed_volume_cm3``, ``rms_depth_error_mm``), ``steps``, ``force_setpoint_N`` and ``strength_scale``.
:func:`summarise` gives the mean and standard deviation of every column; :func:`write_table` writes the rows and
the summary as Markdown and CSV.

The metrics come from ``policies.force_metrics.episode_force_metrics`` (contract §5) when that module exists;
until then a local implementation with the same signature and keys is used.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fdn_env.envs.force_reward import FORCE_REWARD_TERMS
from policies.force_metrics import episode_force_metrics

__all__ = ["METRIC_COLUMNS", "evaluate_episodes", "episode_force_metrics", "summarise", "write_table"]

#: the columns of the evaluation table, in order
METRIC_COLUMNS = (
    "return",
    "rms_force_error_N",
    "max_abs_force_error_N",
    "time_over_limit_s",
    "removed_volume_cm3",
    "rms_depth_error_mm",
)


def evaluate_episodes(
    venv: Any, policy: Any, seeds: Sequence[int], deterministic: bool = True, options: dict[str, Any] | None = None
) -> list[dict[str, float]]:
    """One row of metrics per seeded episode (see the module docstring).

    Args:
        venv: an SB3 ``VecEnv`` with exactly one env (``VecNormalize`` in eval mode is fine) whose ``info`` has the
            ``ForceGrinding-v0`` keys.
        policy: anything with SB3's ``predict(obs, state, episode_start, deterministic)``.
        seeds: one episode per seed (``venv.seed(seed)`` before its reset).
        deterministic: passed to ``predict``.
        options: reset options for every episode (``venv.set_options``), e.g. ``{"force_setpoint": 150.0}``.
    """
    if venv.num_envs != 1:
        raise ValueError(f"evaluate_episodes: needs a VecEnv with one env, got num_envs={venv.num_envs}")
    if hasattr(policy, "reset"):
        policy.reset()
    try:
        dt = float(venv.get_attr("dt")[0])
    except (AttributeError, KeyError):
        dt = 0.01  # the package's 100 Hz control period
    rows = []
    for seed in seeds:
        venv.seed(int(seed))
        if options:
            venv.set_options(options)
        obs = venv.reset()
        state, episode_start = None, np.ones((1,), dtype=bool)
        fn, sp, contact, depth_err = [], [], [], []
        total, steps, info = 0.0, 0, {}
        limit, strength = math.inf, float("nan")
        while True:
            action, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
            obs, _, dones, infos = venv.step(action)
            info = infos[0]
            episode_start = np.asarray(dones, dtype=bool)
            steps += 1
            total += float(sum(info[k] for k in FORCE_REWARD_TERMS))
            if not info.get("static", False):
                fn.append(info["normal_force"])
                sp.append(info["force_setpoint"])
                contact.append(info["contact"])
                depth_err.append(info.get("depth_error", 0.0))
            limit, strength = float(info["force_limit"]), float(info.get("strength_scale", float("nan")))
            if bool(dones[0]):
                break
        metrics = episode_force_metrics(
            np.asarray(fn), np.asarray(sp), np.asarray(contact, dtype=bool), float(info["removed_volume"]),
            np.asarray(depth_err), dt, limit,
        )
        rows.append({"seed": int(seed), "return": total, **metrics, "steps": steps,
                     "force_setpoint_N": float(sp[0]) if sp else float("nan"), "strength_scale": strength})
    return rows


def summarise(rows: Sequence[dict[str, float]], columns: Sequence[str] = METRIC_COLUMNS) -> dict[str, float]:
    """``{column_mean, column_std}`` over ``rows`` (NaNs ignored), plus ``episodes``."""
    out: dict[str, float] = {"episodes": float(len(rows))}
    for col in columns:
        values = np.array([r[col] for r in rows], dtype=np.float64)
        finite = values[np.isfinite(values)]
        out[f"{col}_mean"] = float(finite.mean()) if finite.size else float("nan")
        out[f"{col}_std"] = float(finite.std()) if finite.size else float("nan")
    return out


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else "nan"
    return str(value)


def write_table(rows: Sequence[dict[str, Any]], out_dir: str | Path, name: str = "eval") -> dict[str, Path]:
    """Write ``rows`` to ``<out_dir>/<name>.csv`` and a Markdown table (rows + mean ± std) to ``<name>.md``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not rows:
        raise ValueError("write_table: no rows")
    columns = list(rows[0])
    csv_path, md_path = out / f"{name}.csv", out / f"{name}.md"
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in columns) + " |" for r in rows]
    stats = summarise(rows, [c for c in METRIC_COLUMNS if c in columns])
    lines += ["", "| metric | mean | std |", "|---|---|---|"]
    for c in (c for c in METRIC_COLUMNS if c in columns):
        lines.append(f"| {c} | {_fmt(stats[c + '_mean'])} | {_fmt(stats[c + '_std'])} |")
    lines += ["", "return: higher is better; force errors, time over the limit and depth error: lower is better; "
              "removed volume: more material removed. Force errors are over in-contact samples after the static phase."]
    md_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return {"csv": csv_path, "markdown": md_path}
