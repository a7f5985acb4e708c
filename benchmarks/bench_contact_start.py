"""Does random exploration meet the block? ``Grinding-v0``'s contact start against a start clear of the wall.

    python benchmarks/bench_contact_start.py [--seeds 40] [--seconds 5]

For each seed (sessions drawn at random) the env is reset with its default contact start (``engage_seconds=2``:
``reset`` feeds the drum into the slot's end wall until the picks touch it) and with ``engage_seconds=0`` (the
picks 0–0.3 mm clear of the wall, plus the servo's drift), then stepped with uniform random actions for
``--seconds``. Prints, per variant: the share of resets that begin in contact, the time from the episode start to
the first contact under random actions (median / max, and how many never touch), the share of steps in contact,
and the reset's extra simulated time. Target (issue 7): in contact at reset, or within 1 s, for every seed.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import fdn_env  # noqa: E402, F401  (registers the envs)


def run(env: gym.Env, seed: int) -> dict[str, float]:
    """One episode of uniform random actions; contact figures relative to the episode start."""
    _, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    t0 = float(info["t"])
    first = 0.0 if info["contact"] else None
    steps = touching = 0
    while True:
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        touching += bool(info["contact"])
        if first is None and info["contact"]:
            first = float(info["t"]) - t0
        if terminated or truncated:
            break
    return {"at_reset": float(first == 0.0), "first": np.inf if first is None else first,
            "share": touching / steps, "reset_s": t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=40, help="episodes per variant (default 40)")
    parser.add_argument("--seconds", type=float, default=5.0, help="episode length, s (default 5)")
    args = parser.parse_args()
    for label, engage in (("contact start (default)", 2.0), ("clear start (engage_seconds=0)", 0.0)):
        env = gym.make("fdn_env/Grinding-v0", session="random", episode_seconds=args.seconds, engage_seconds=engage)
        rows = [run(env, seed) for seed in range(args.seeds)]
        env.close()
        first = np.array([r["first"] for r in rows])
        met = np.isfinite(first)
        within = int(np.sum(first <= 1.0))
        print(f"{label}: in contact at reset {np.mean([r['at_reset'] for r in rows]):.0%}; first contact under "
              f"random actions median {np.median(first[met]) if met.any() else float('nan'):.2f} s, max "
              f"{first[met].max() if met.any() else float('nan'):.2f} s, within 1 s {within}/{len(rows)}, never "
              f"{int((~met).sum())}/{len(rows)}; steps in contact {np.mean([r['share'] for r in rows]):.0%}; "
              f"reset adds {np.mean([r['reset_s'] for r in rows]):.2f} s of simulated time", flush=True)


if __name__ == "__main__":
    main()
