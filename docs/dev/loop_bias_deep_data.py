"""Experiment: operator episodes plunging deeper than the paper's d_z band (loop-coverage data)."""
import sys

import numpy as np

from fdn_env.dataset import simulate_episode
from fdn_env.generate import EpisodeSpec, generate_dataset


def deep_episode(seed, session, seconds=None):
    rng = np.random.default_rng([int(seed), 0xD2])
    d_z = float(rng.uniform(0.016, 0.040))
    return simulate_episode(seed=seed, session=session, seconds=seconds, params={"d_z": d_z})

if __name__ == "__main__":
    out = sys.argv[1]
    specs = [EpisodeSpec(f"deep-{s}-{k}", s, 9000 + 10 * k + (s == "stiff"), None) for s in ("soft", "stiff") for k in range(1, 5)]
    r = generate_dataset(out, specs, workers=2, episode_fn=deep_episode, info={"command": "deep_data experiment"})
    print("wall", r.wall_s)
