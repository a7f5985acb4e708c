"""Quick drum-speed probe of a candidate physics change under constant Grinding-v0 actions (session-15 notes).

    PYTHONPATH=. MUJOCO_GL=egl python docs/dev/issue7_constant_actions.py [--session stiff] [--seconds 20]
        [--acts="-1,-1;0,-1;-1,0"] [--params JSON] [--scale JSON] [--config JSON]

``--params`` / ``--scale`` as in ``docs/dev/issue7_candidate.py`` (sampled session parameters pinned or scaled);
``--config`` is the env's ``sim_config`` (e.g. ``{"geometry": {"mount_zeta": 0.3}}``), ``--env-kwargs`` other
``Grinding-v0`` arguments (e.g. ``{"max_tool_speed": 0.0025}``). For each action (seeds 11,
12, ... as ``benchmarks/bench_contact_fuzz.py`` numbers its constant actions) prints the largest and median drum
speed (|Δ tool_position| / 10 ms), the F/T flange's largest speed, the mean and largest contact force and the
99th-percentile drum speed per newton of mean force. ~5 s per action: a screen to run before the full benchmark
(the push-down actions are where the drum-speed target fails).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from issue7_candidate import install  # noqa: E402

import fdn_env  # noqa: E402, F401  (registers the envs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--params", type=json.loads, default={})
    parser.add_argument("--scale", type=json.loads, default={})
    parser.add_argument("--config", type=json.loads, default={})
    parser.add_argument("--session", default="stiff")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--acts", default="-1,-1;0,-1;-1,0", help='actions "x,z;x,z;..." in [-1, 1]')
    parser.add_argument("--env-kwargs", type=json.loads, default={}, help='Grinding-v0 arguments, e.g. '
                        '\'{"max_tool_speed": 0.0025}\'')
    args = parser.parse_args()
    install(args.params, args.scale, {})
    actions = [tuple(float(v) for v in s.split(",")) for s in args.acts.split(";")]
    env = gym.make("fdn_env/Grinding-v0", session=args.session, episode_seconds=args.seconds,
                   sim_config=args.config or None, **args.env_kwargs)
    for i, a in enumerate(actions):
        _, info = env.reset(seed=11 + i)
        prev = np.asarray(info["tool_position"], dtype=float)
        flange_prev = env.unwrapped._last_step.sensor_position.copy()
        speed, flange_speed, force = [], [], []
        while True:
            _, _, terminated, truncated, info = env.step(np.array(a, dtype=np.float32))
            pos = np.asarray(info["tool_position"], dtype=float)
            speed.append(np.linalg.norm(pos - prev) / 0.01)
            prev = pos
            flange = env.unwrapped._last_step.sensor_position
            flange_speed.append(np.linalg.norm(flange - flange_prev) / 0.01)
            flange_prev = flange.copy()
            force.append(np.linalg.norm(env.unwrapped._last_step.wrench_true_base[:3]))
            if terminated or truncated:
                break
        v, f = np.array(speed), np.array(force)
        print(f"{args.session} {a}: drum speed max {v.max():.2f} median {np.median(v):.3f} m/s, flange max "
              f"{max(flange_speed):.2f} m/s, |f| mean {f.mean():.0f} max {f.max():.0f} N, p99 speed / mean |f| "
              f"{1000 * np.percentile(v, 99) / f.mean():.2f} mm/s per N, diverged {info['diverged']}", flush=True)
    env.close()


if __name__ == "__main__":
    main()
