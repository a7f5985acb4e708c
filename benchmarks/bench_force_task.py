"""Does force information matter on ``fdn_env/ForceGrinding-v0``? Scripted position-only vs true-force P control.

    python benchmarks/bench_force_task.py [--episodes 20] [--kp 2.0] [--out DIR]

Calibrates the normal force per unit infeed action at the nominal material (:func:`calibrate_force_gain`, seeds
10000-10002), then evaluates on the same seeded episodes (seeds 0..N-1: set-point, material strength and feed
drawn per episode):

* ``zero`` — no infeed (feed only): the force floor of the slot geometry;
* ``position-only`` — infeed = set-point / gain, no force feedback;
* ``true-force P`` — the same feed-forward + P on the low-passed true normal force (``kp``).

Prints the table (mean ± std over episodes) and, with ``--out``, writes each policy's rows as Markdown + CSV.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import fdn_env  # noqa: E402, F401  (registers the envs)
from policies.force_eval import METRIC_COLUMNS, evaluate_episodes, summarise, write_table  # noqa: E402
from policies.scripted_force import (  # noqa: E402
    PositionOnlyForcePolicy,
    TrueForcePController,
    TrueNormalForceObservation,
    calibrate_force_gain,
)

ENV_ID = "fdn_env/ForceGrinding-v0"


class _Zero:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((1, 1), dtype=np.float32), state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes (seeds 0..N-1) [20]")
    parser.add_argument("--kp", type=float, default=2.0, help="P gain of the true-force controller [2.0]")
    parser.add_argument("--out", default=None, help="directory for the per-policy Markdown/CSV tables")
    args = parser.parse_args()

    t0 = time.perf_counter()
    gain = calibrate_force_gain(gym.make(ENV_ID))
    print(f"calibrated gain: {gain:.1f} N per unit action (nominal material, mid feed), "
          f"{time.perf_counter() - t0:.1f} s")
    venv = DummyVecEnv([lambda: TrueNormalForceObservation(gym.make(ENV_ID))])
    policies = {
        "zero": _Zero(),
        "position-only": PositionOnlyForcePolicy(gain),
        f"true-force P (kp={args.kp:g})": TrueForcePController(gain, kp=args.kp),
    }
    seeds = list(range(args.episodes))
    cols = ["return", "rms_force_error_N", "max_abs_force_error_N", "time_over_limit_s", "removed_volume_cm3"]
    print(f"\n{ENV_ID}, {args.episodes} episodes (seeds 0..{args.episodes - 1}), mean ± std over episodes")
    print(f"| policy | {' | '.join(cols)} |")
    print("|---|" + "---|" * len(cols))
    for name, policy in policies.items():
        t1 = time.perf_counter()
        rows = evaluate_episodes(venv, policy, seeds)
        stats = summarise(rows, METRIC_COLUMNS)
        cells = [f"{stats[c + '_mean']:.3g} ± {stats[c + '_std']:.2g}" for c in cols]
        print(f"| {name} | {' | '.join(cells)} |   ({time.perf_counter() - t1:.1f} s)")
        if args.out:
            slug = name.split(" (")[0].replace(" ", "_").replace("-", "_")
            write_table(rows, args.out, name=slug)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
