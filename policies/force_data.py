"""Episode records of the constant-force task: training data for estimators that will sit in the force loop.

The default dataset (``fdn simulate``) is the paper's: a scripted operator who plunges and traverses at a slow
feed. A closed loop on ``fdn_env/ForceGrinding-v0`` drives the arm differently — a feed of 1–2 mm/s with the infeed
modulated by a force controller, softer and stronger material — so an estimator trained only on the operator's
episodes meets inputs it has not seen (``fdn closed-loop`` measured a 30–140 N bias on the normal force). This
module records ForceGrinding-v0 episodes in the same :class:`estimator.episodes.Episode` layout as the simulator's
own datasets, driven by a randomised true-force PI controller (privileged: it reads the true normal force, as a
data-collection controller may) with exploration noise, so that the records cover what a deployed controller does.

``simulate_force_episode(seed, session, seconds)`` is an ``episode_fn`` for :func:`fdn_env.generate.generate_dataset`
(module-level, picklable); ``fdn simulate --task force`` writes a whole dataset of them.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from estimator._version import __version__
from estimator.episodes import Episode
from fdn_env.dataset import ROBOT_NAME, episode_from_steps

__all__ = ["simulate_force_episode", "FORCE_EPISODE_SECONDS", "NOMINAL_FORCE_GAIN"]

#: default length of a force-task record (after the static phase), s
FORCE_EPISODE_SECONDS = 30.0
#: normal force per unit infeed action at the nominal material, N (``benchmarks/bench_force_task.py``)
NOMINAL_FORCE_GAIN = 293.0


def simulate_force_episode(seed: int, session: str, seconds: float | None = None) -> Episode:
    """One ForceGrinding-v0 episode under a randomised force controller, as an episode record (100 Hz).

    The controller: feed-forward ``f_set / g`` plus PI on the low-passed true normal force (gain ``g`` =
    :data:`NOMINAL_FORCE_GAIN` × U(0.7, 1.4), ``kp`` U(0.5, 3), ``ki`` U(0, 1) /s), a set-point that steps to a new
    U(50, 250) N value every U(3, 8) s, and Ornstein-Uhlenbeck exploration noise on the action (std U(0.05, 0.25),
    0.3 s). Every draw comes from ``seed``; the same seed gives the same record.

    Args:
        seed: episode seed (env and controller).  session: "soft" or "stiff".
        seconds: record length after the static phase, s (default :data:`FORCE_EPISODE_SECONDS`).

    Returns:
        An :class:`~estimator.episodes.Episode` with ``q``, ``u`` (Δp readings), raw F/T, sensor pose, metadata
        (``task: "force_grinding"``, static window = the env's static phase) and ground-truth extras.
    """
    from fdn_env.envs.force_grinding_env import ForceGrindingEnv, normal_force
    from policies.scripted_force import TrueForcePController

    seconds = FORCE_EPISODE_SECONDS if seconds is None else float(seconds)
    if not seconds > 0:
        raise ValueError(f"simulate_force_episode: seconds must be > 0, got {seconds!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x46]))
    env = ForceGrindingEnv(session=session, episode_seconds=seconds, setpoint_range=(50.0, 250.0))
    obs, info = env.reset(seed=int(seed))
    base = env
    ctrl = TrueForcePController(gain=NOMINAL_FORCE_GAIN * float(rng.uniform(0.7, 1.4)),
                                kp=float(rng.uniform(0.5, 3.0)), ki=float(rng.uniform(0.0, 1.0)))
    noise_std = float(rng.uniform(0.05, 0.25))
    noise_tau = 0.3
    dt = base.dt
    phi = math.exp(-dt / noise_tau)
    noise = 0.0
    setpoint = float(obs["force_setpoint"][0])
    next_change = base.static_seconds + float(rng.uniform(3.0, 8.0))
    rows = [base._last_step]
    infos = [info]
    done = False
    while not done:
        t = float(info["t"])
        if t >= next_change:
            setpoint = float(rng.uniform(50.0, 250.0))
            next_change = t + float(rng.uniform(3.0, 8.0))
        ctrl_obs = {"force_setpoint": np.array([setpoint]), "normal_force": np.array([normal_force(info["wrench"])])}
        action, _ = ctrl.predict(ctrl_obs)
        noise = phi * noise + noise_std * math.sqrt(1.0 - phi * phi) * float(rng.standard_normal())
        action = np.clip(np.asarray(action, dtype=np.float64) + noise, -1.0, 1.0).astype(np.float32)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if info["diverged"]:
            break
        rows.append(base._last_step)
        infos.append(info)
    env.close()
    t = np.array([s.t for s in rows])
    sp = base.sim.session_params
    contact = np.array([s.contact for s in rows], dtype=bool)
    metadata = {
        "name": f"force-{session}_{seed}",
        "robot": ROBOT_NAME,
        "session": session,
        "seed": int(seed),
        "version": __version__,
        "sampling_rate_hz": 1.0 / dt,
        "material": sp.material.as_dict(),
        "static_window_s": [0.0, float(min(base.static_seconds, t[-1]))],
        "joint_names": ["J1", "J2", "J3", "J4", "J5", "J6"],
        "u_kind": base.sim.u_kind,
        "task": "force_grinding",
        "controller": {"kind": "true_force_pi", "gain": ctrl.gain, "kp": ctrl.kp, "ki": ctrl.ki,
                       "noise_std": noise_std, "noise_tau_s": noise_tau},
        "strength_scale": float(infos[0]["strength_scale"]),
        "feed_m_s": float(infos[0]["feed"]),
        "in_contact_s": float(contact.sum() * dt),
        "session_params": sp.as_dict(),
        "diverged": bool(info["diverged"]),
        "mujoco_version": mujoco.__version__,
        "wrench_true_convention": "sensor reading of the cutting wrench, base frame, about the sensor origin",
    }
    return episode_from_steps(rows, dt, metadata)
