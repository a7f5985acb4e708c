"""Env speed: ``fdn_env/Grinding-v0`` steps/s against Gymnasium ``Pusher-v5`` in the same run, and the dataset
generation time estimate.

    python benchmarks/bench_env.py [--steps 3000] [--pusher-steps 15000] [--rounds 5] [--gen-seconds 10]
                                   [--workers 2] [--config '{"drum_path": "linear"}']

Prints (one line each): Grinding-v0 steps/s with random tool-velocity actions; the same with the scripted
operator driving from 3 s into a slot-start episode (the drum is cutting); Pusher-v5 steps/s; the ratios of both
to Pusher-v5 (issue 7 target: >= 0.3 while cutting); and the wall time of ``simulate_episode`` per simulated
second per session, extrapolated to the default 12-episode dataset (the paper's 3948.7 s of robot time) on
``--workers`` processes.
Single-threaded BLAS is forced, and the envs are timed in interleaved rounds (median per env), so a shared,
busy machine slows them alike. ``--config`` (JSON) is the Grinding-v0 envs' ``sim_config`` and the dataset
estimate's ``config`` (a candidate physics setting).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import fdn_env  # noqa: E402,F401  (registers the envs)
from fdn_env.commands import sim_config_arg  # noqa: E402

PAPER_ROBOT_TIME_S = 3948.73  # Table I total duration of the 12 episodes


def timed_steps(env: gym.Env, actions: list, state: dict) -> float:
    """Seconds spent in ``env.step`` over ``actions``; episode ends trigger an (untimed) reset."""
    elapsed = 0.0
    for a in actions:
        start = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        elapsed += time.perf_counter() - start
        if term or trunc:
            state["resets"] += 1
            env.reset()
    return elapsed


def interleaved_rates(envs: dict[str, gym.Env], steps: dict[str, int], rounds: int, seed: int = 0) -> dict:
    """Median steps/s of each env over ``rounds`` interleaved rounds (shares the machine's load fairly)."""
    rates: dict[str, list[float]] = {name: [] for name in envs}
    states = {name: {"resets": 0} for name in envs}
    for name, env in envs.items():
        env.reset(seed=seed)
        env.action_space.seed(seed)
        timed_steps(env, [env.action_space.sample() for _ in range(20)], states[name])  # warm-up
    for _ in range(rounds):
        for name, env in envs.items():
            n = max(steps[name] // rounds, 1)
            actions = [env.action_space.sample() for _ in range(n)]
            rates[name].append(n / timed_steps(env, actions, states[name]))
    return {name: float(np.median(r)) for name, r in rates.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000, help="Grinding-v0 steps to time (per variant)")
    parser.add_argument("--pusher-steps", type=int, default=15000, help="Pusher-v5 steps to time")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds (median reported)")
    parser.add_argument("--gen-seconds", type=float, default=10.0, help="simulated seconds per session to time")
    parser.add_argument("--workers", type=int, default=2, help="processes assumed for the dataset estimate")
    parser.add_argument("--config", type=sim_config_arg, default=None, help="SimConfig fields, JSON")
    args = parser.parse_args()

    envs = {
        "grinding": gym.make("fdn_env/Grinding-v0", episode_seconds=60.0, sim_config=args.config),
        "operated": gym.make("fdn_env/Grinding-v0", episode_seconds=60.0, operator=True, warmup_seconds=3.0,
                             sim_config=args.config),
        "pusher": gym.make("Pusher-v5"),
    }
    steps = {"grinding": args.steps, "operated": args.steps, "pusher": args.pusher_steps}
    rates = interleaved_rates(envs, steps, args.rounds)
    for env in envs.values():
        env.close()
    print(f"Grinding-v0 (random tool-velocity actions): {rates['grinding']:,.0f} steps/s")
    print(f"Grinding-v0 (scripted operator, cutting):   {rates['operated']:,.0f} steps/s")
    print(f"Pusher-v5 (random actions):                 {rates['pusher']:,.0f} steps/s")
    print(f"ratio Grinding-v0 / Pusher-v5: {rates['grinding'] / rates['pusher']:.3f}; "
          f"cutting: {rates['operated'] / rates['pusher']:.3f} (target >= 0.3 while cutting)")

    from fdn_env.dataset import simulate_episode

    per_sim_second = []
    for i, session in enumerate(("soft", "stiff")):
        start = time.perf_counter()
        episode = simulate_episode(seed=1000 + i, session=session, seconds=args.gen_seconds, config=args.config)
        wall = time.perf_counter() - start
        per_sim_second.append(wall / episode.duration_s)
        print(
            f"simulate_episode({session!r}, {args.gen_seconds:g} s): {wall:.2f} s wall, "
            f"{episode.duration_s / wall:.1f}x real time"
        )
    mean_rate = float(np.mean(per_sim_second))
    serial = mean_rate * PAPER_ROBOT_TIME_S
    print(
        f"default 12-episode dataset ({PAPER_ROBOT_TIME_S / 60:.1f} min of robot time): estimated "
        f"{serial / 60:.1f} min serial, {serial / args.workers / 60:.1f} min on {args.workers} workers "
        "(target <= 10 min)"
    )


if __name__ == "__main__":
    main()
