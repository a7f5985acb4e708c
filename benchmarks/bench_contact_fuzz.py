"""Is the contact stable under any in-range action? (issue 7 acceptance figure)

    python benchmarks/bench_contact_fuzz.py [--fuzz 1000] [--seconds 3] [--constant-seconds 20]
        [--config '{"drum_path": "linear"}']

Part 1: ``Grinding-v0`` under each of 9 constant actions (corners, edge mid-points and centre of the action box)
for ``--constant-seconds`` per session. Part 2: ``--fuzz`` episodes of ``--seconds`` with seeded random actions
of four kinds (uniform, out of range ×3, bang-bang, push-down). Prints divergences, the largest drum speed seen on
any step (and the F/T flange's, i.e. the arm's own motion without the elastomer tool mount's vibration), the largest
contact force and whether any NaN reached an observation. Target: no divergence, drum speed
≤ 0.2 m/s at every step, no NaN. ``--config`` (JSON) is every env's ``sim_config`` (a candidate physics setting).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import fdn_env  # noqa: E402, F401  (registers the envs)
from fdn_env.commands import sim_config_arg  # noqa: E402

CONSTANT_ACTIONS = [(x, z) for x in (-1.0, 0.0, 1.0) for z in (-1.0, 0.0, 1.0)]


def run_episode(env: gym.Env, seed: int, actions) -> dict[str, float]:
    """Step ``env`` with ``actions(k, rng)`` until the episode ends; the episode's stability figures."""
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    prev = np.asarray(info["tool_position"], dtype=float)
    flange_prev = env.unwrapped._last_step.sensor_position.copy()
    vmax = fmax = flange_vmax = 0.0
    nan = False
    diverged = False
    k = 0
    while True:
        obs, _, terminated, truncated, info = env.step(actions(k, rng))
        k += 1
        pos = np.asarray(info["tool_position"], dtype=float)
        vmax = max(vmax, float(np.linalg.norm(pos - prev)) / 0.01)
        prev = pos
        flange = env.unwrapped._last_step.sensor_position  # the arm's own motion, without the tool mount's
        flange_vmax = max(flange_vmax, float(np.linalg.norm(flange - flange_prev)) / 0.01)
        flange_prev = flange.copy()
        fmax = max(fmax, float(np.linalg.norm(info["wrench"][:3])))
        nan |= not np.all(np.isfinite(obs))
        diverged |= bool(info["diverged"])
        if terminated or truncated:
            break
    return {"vmax": vmax, "flange_vmax": flange_vmax, "fmax": fmax, "nan": nan, "diverged": diverged}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--fuzz", type=int, default=1000, help="fuzzed episodes (default 1000)")
    parser.add_argument("--seconds", type=float, default=3.0, help="fuzzed episode length, s (default 3)")
    parser.add_argument("--constant-seconds", type=float, default=20.0, help="constant-action episodes, s")
    parser.add_argument("--config", type=sim_config_arg, default=None, help="SimConfig fields for every env, JSON")
    args = parser.parse_args()
    results = []
    for session in ("soft", "stiff"):
        env = gym.make("fdn_env/Grinding-v0", session=session, episode_seconds=args.constant_seconds,
                       sim_config=args.config)
        for i, a in enumerate(CONSTANT_ACTIONS):
            r = run_episode(env, 11 + i, lambda k, rng, a=a: np.array(a, dtype=np.float32))
            results.append(r)
            print(f"{session:5s} constant {a}: drum speed max {r['vmax']:.3f} m/s (flange {r['flange_vmax']:.3f}), "
                  f"|f| max {r['fmax']:.0f} N, "
                  f"diverged {r['diverged']}, NaN {r['nan']}", flush=True)
        env.close()
    kinds = ("uniform", "out_of_range", "bang_bang", "push_down")

    def fuzz_action(kind: str):
        def act(k, rng):
            if kind == "uniform":
                return rng.uniform(-1, 1, 2).astype(np.float32)
            if kind == "out_of_range":
                return rng.uniform(-3, 3, 2).astype(np.float32)
            if kind == "bang_bang":
                return np.sign(rng.uniform(-1, 1, 2)).astype(np.float32)
            return np.array([rng.uniform(-1, 1), -1.0], dtype=np.float32)
        return act

    env = gym.make("fdn_env/Grinding-v0", session="random", episode_seconds=args.seconds, sim_config=args.config)
    fuzz = []
    for i in range(args.fuzz):
        fuzz.append(run_episode(env, 1000 + i, fuzz_action(kinds[i % len(kinds)])))
    env.close()
    for name, rows in (("constant", results), ("fuzz", fuzz)):
        if rows:
            print(f"{name}: {len(rows)} episodes, diverged {sum(r['diverged'] for r in rows)}, "
                  f"drum speed max {max(r['vmax'] for r in rows):.3f} m/s (target <= 0.2; flange "
                  f"{max(r['flange_vmax'] for r in rows):.3f} m/s), "
                  f"|f| max {max(r['fmax'] for r in rows):.0f} N, NaN {any(r['nan'] for r in rows)}")


if __name__ == "__main__":
    main()
