"""Leave-one-out R² of the linear map [u, q] -> 1 Hz wrench (in contact) per episode of a default dataset, with u
the paper's Δp and with the load pressure p_A − (A_B/A_A) p_B (same physics, ``SimConfig.actuation_signal``).

    PYTHONPATH=. MUJOCO_GL=egl python docs/dev/issue7_loo_by_signal.py [SEED] [CONFIG_JSON]

SEED is the dataset's base seed (``fdn simulate --seed``; default 2, the seed whose soft-4 misses the issue-7
target); CONFIG_JSON more SimConfig fields (e.g. ``'{"drum_position": "current"}'``). Prints the median, the
minimum and every episode's R² for both signals (~2 min on 2 processes).
"""

from __future__ import annotations

import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from fdn_env.dataset import simulate_episode  # noqa: E402
from fdn_env.fidelity import leave_one_out_r2  # noqa: E402
from fdn_env.generate import default_specs  # noqa: E402


def _one(job):
    spec, signal, config = job
    ep = simulate_episode(seed=spec.seed, session=spec.session, seconds=spec.seconds,
                          config={**config, "actuation_signal": signal})
    ep.metadata["name"] = spec.name
    return ep


def main() -> None:
    seed = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    config = json.loads(sys.argv[2]) if len(sys.argv) > 2 else {}
    if not isinstance(config, dict) or "actuation_signal" in config:
        raise SystemExit(f"issue7_loo_by_signal: CONFIG_JSON must be an object without actuation_signal, "
                         f"got {config!r}")
    specs = default_specs(seed=seed)
    for signal in ("differential", "load"):
        with ProcessPoolExecutor(2) as pool:
            episodes = list(pool.map(_one, [(s, signal, config) for s in specs]))
        r2 = leave_one_out_r2(episodes)
        values = list(r2.values())
        print(f"{signal:12s} median {np.median(values):.2f} min {min(values):.2f} "
              + " ".join(f"{k} {v:.2f}" for k, v in r2.items()))


if __name__ == "__main__":
    main()
