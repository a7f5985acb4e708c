"""Simulate one excavation episode with the scripted operator and return it as an ``estimator.episodes.Episode``."""

from __future__ import annotations

import mujoco
import numpy as np

from estimator._version import __version__
from estimator.episodes import Episode
from fdn_env.operator import PHASES, ScriptedOperator
from fdn_env.sim import GrindingSimulator, SimConfig

__all__ = ["simulate_episode", "episode_from_steps", "ROBOT_NAME", "MAX_EPISODE_S"]

ROBOT_NAME = "hydra_uw3_sim"
#: hard cap on a plan-driven episode, s
MAX_EPISODE_S = 900.0


def simulate_episode(
    seed: int,
    session: str,
    seconds: float | None = None,
    config: SimConfig | dict | None = None,
    params: dict | None = None,
    simulator: GrindingSimulator | None = None,
) -> Episode:
    """Run the simulator + scripted operator for one episode.

    Args:
        seed: episode seed (same seed -> bitwise-identical episode).
        session: "soft" or "stiff".
        seconds: episode length [s]; None follows the operator's plan (150–600 s). Short episodes (< 120 s) start
            inside a pre-cut slot so contact begins within ~1–2 s after the static phase.
        config: simulator config (ignored when ``simulator`` is given).
        params: extra session overrides (``fdn_env.sessions.OVERRIDE_KEYS``).
        simulator: reuse an existing simulator (saves the model build).

    Returns:
        An ``Episode`` at 100 Hz: ``q`` (N, 6) encoder readings, ``u`` (N, 6) Δp [Pa], ``wrench_raw`` (N, 6) sensor
        frame, sensor pose, metadata (plan, material, static window, ...) and ground-truth extras
        (``wrench_true_base``, ``contact``, ``removed_volume``, ``depth``, ``tool_position``, ``qvel_true``,
        ``phase``).
    """
    if seconds is not None and not (seconds > 0.05):
        raise ValueError(f"simulate_episode: seconds must be > 0.05 or None, got {seconds!r}")
    sim = simulator or GrindingSimulator(config)
    overrides = dict(params or {})
    if seconds is not None:
        overrides["seconds"] = float(seconds)
    step = sim.reset(seed, session, overrides)
    sp = sim.session_params
    op = ScriptedOperator(sp, np.random.default_rng(sp.operator_seed), sim.surface_height, sp.tool.radius)
    n_max = int(round((seconds if seconds is not None else MAX_EPISODE_S) / sim.dt))
    phase_code = {p: i for i, p in enumerate(PHASES)}
    rows: list = []
    phases: list[int] = []
    diverged = False
    while True:
        rows.append(step)
        v, pitch_rate = op.command(step)
        phases.append(phase_code[op.phase])
        if len(rows) >= n_max or op.done:
            break
        step = sim.step(sim.tool_velocity_to_valve(v, pitch_rate))
        if step.diverged:
            diverged = True
            break
    t = np.array([s.t for s in rows], dtype=np.float64)
    t = np.round(t / sim.dt) * sim.dt
    contact = np.array([s.contact for s in rows], dtype=bool)
    tool = np.array([s.tool_position for s in rows])
    plan = sp.plan
    in_contact = float(contact.sum() * sim.dt)
    if contact.any():
        xs = tool[contact, 0]
        d_x = float(xs.max() - xs.min())
    else:
        d_x = 0.0
    depth = np.array([s.depth for s in rows])
    metadata = {
        "name": f"{session}_{seed}",
        "robot": ROBOT_NAME,
        "session": session,
        "seed": int(seed),
        "version": __version__,
        "sampling_rate_hz": 1.0 / sim.dt,
        "material": sp.material.as_dict(),
        "static_window_s": [0.0, float(min(plan.static_s, t[-1]))],
        "joint_names": ["J1", "J2", "J3", "J4", "J5", "J6"],
        "u_kind": sim.u_kind,
        "plan": plan.as_dict(),
        "d_x_plan_m": plan.d_x,
        "d_z_plan_m": plan.d_z,
        "feed_plan_m_s": plan.feed,
        "d_x_m": d_x,
        "d_z_m": float(depth.max()),
        "in_contact_s": in_contact,
        "mean_vx_m_s": float(-d_x / in_contact) if in_contact > 0 else 0.0,
        "phases": [[name, t0] for name, t0 in op.phase_log],
        "phase_names": list(PHASES),
        "session_params": sp.as_dict(),
        "diverged": diverged,
        "mujoco_version": mujoco.__version__,
        "wrench_true_convention": "sensor reading of the cutting wrench, base frame, about the sensor origin",
    }
    return episode_from_steps(rows, sim.dt, metadata, {"phase": np.array(phases, dtype=np.int8)})


def episode_from_steps(steps: list, dt: float, metadata: dict, extras: dict | None = None) -> Episode:
    """An :class:`Episode` from a list of the simulator's 100 Hz :class:`~fdn_env.sim.SimStep` samples.

    Readings (``q``, ``u`` = Δp, raw F/T, sensor pose) and the ground-truth extras (``wrench_true_base``,
    ``contact``, ``removed_volume``, ``depth``, ``tool_position``, ``qvel_true``) come from the steps; time stamps are
    rounded to the ``dt`` grid [s]; ``extras`` adds more per-sample arrays.
    """
    t = np.round(np.array([s.t for s in steps], dtype=np.float64) / dt) * dt
    return Episode(
        t=t,
        q=np.array([s.q for s in steps]),
        u=np.array([s.dp for s in steps]),
        wrench_raw=np.array([s.ft_raw for s in steps]),
        sensor_rotation=np.array([s.sensor_rotation for s in steps]),
        sensor_position=np.array([s.sensor_position for s in steps]),
        metadata=metadata,
        extras={
            "wrench_true_base": np.array([s.wrench_true_base for s in steps]),
            "contact": np.array([s.contact for s in steps], dtype=bool),
            "removed_volume": np.array([s.removed_volume for s in steps]),
            "depth": np.array([s.depth for s in steps]),
            "tool_position": np.array([s.tool_position for s in steps]),
            "qvel_true": np.array([s.qvel for s in steps]),
            **(extras or {}),
        },
    )
