"""Training return of the RL study's runs per 25k-step window (README, "Sensorless force control with RL").

For each mode and seed under ``--study``: the mean return of the training episodes ending in each window (all
envs; env steps counted as in ``docs/dev/rl_teacher_std_probe.py``), and the mean over the seeds found. Used to
compare the fdn_handover runs' sensor phase (first 150k steps) with the sensor runs' and their FDN phase with its
own start.

    PYTHONPATH=. python docs/dev/rl_training_windows.py [--modes sensor fdn_handover] [--steps 300000]
        [--study results/rl_study]

``--study results/previous_physics/rl_study`` reads the runs of the physics before session 18.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rl_teacher_std_probe import WINDOW, windows  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", default="results/rl_study", help="committed RL study [results/rl_study]")
    p.add_argument("--modes", nargs="+", default=["sensor", "fdn_handover", "fdn", "proprio"])
    p.add_argument("--steps", type=int, default=300_000)
    args = p.parse_args()
    print(f"mean training return per {WINDOW // 1000}k-step window, windows ending at "
          f"{WINDOW // 1000}k ... {args.steps // 1000}k")
    for mode in args.modes:
        per_seed = []
        for run in sorted((Path(args.study) / mode).glob("seed*")):
            if not (run / "run.json").is_file():  # unfinished
                continue
            w = windows(run, args.steps)
            per_seed.append(w)
            print(f"  {mode:13s} {run.name}: {np.round(w, 0).astype(int).tolist()}")
        if per_seed:
            print(f"  {mode:13s} mean : {np.round(np.mean(per_seed, axis=0), 0).astype(int).tolist()}")


if __name__ == "__main__":
    main()
