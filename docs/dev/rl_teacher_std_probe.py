"""Does FDN's std channel keep PPO from learning to use the wrench? (README, "Sensorless force control with RL")

In the fdn_teacher runs the training return followed the proprio curve even while the sensor served most episodes;
there, wrench_mean is the sensor's exactly and only wrench_std differs from a sensor run (FDN's std instead of 0).
This trains PPO with the curriculum source held at teacher share 1 (the sensor's mean, FDN's std, every episode) for
``--steps`` and prints its training return (mean of the episodes ending in each 25k-step window, all envs) beside the
committed sensor / proprio / fdn runs' at the same steps. ``--variant fdn_mean_zero_std`` trains on FDN's mean
with ``wrench_std`` held at 0 instead (the observation the sensor-trained policies got when run on FDN).

    MUJOCO_GL=egl OMP_NUM_THREADS=1 PYTHONPATH=. python docs/dev/rl_teacher_std_probe.py [--steps 100000] [--seed 0]
        [--sim-config JSON] [--checkpoint NAME] [--study results/rl_study]

``--study`` names the committed study whose sensor / proprio / fdn runs are printed beside the probe: the current
physics' ``results/rl_study`` by default, ``results/previous_physics/rl_study`` with the previous physics'
``--sim-config '{"drum_position": "previous"}' --checkpoint previous``.
"""
import argparse
from pathlib import Path

import numpy as np

from fdn_env.commands import SIM_CONFIG_HELP, sim_overrides
from policies.sb3 import train_policy

WINDOW = 25_000


def windows(run_dir: Path, steps: int) -> list[float]:
    """Mean training return of the episodes ending in each WINDOW-step window (env steps over all envs)."""
    frames = [np.genfromtxt(f, delimiter=",", skip_header=2, usecols=(0, 1), ndmin=2)
              for f in sorted((run_dir / "monitor").glob("*.monitor.csv"))]  # columns r, l
    n_envs = len(frames)
    ends = np.concatenate([np.cumsum(f[:, 1]) * n_envs for f in frames])  # ~ global env steps
    rets = np.concatenate([f[:, 0] for f in frames])
    return [float(rets[(ends > a) & (ends <= a + WINDOW)].mean()) for a in range(0, steps, WINDOW)]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", choices=("sensor_mean_fdn_std", "fdn_mean_zero_std"), default="sensor_mean_fdn_std",
                   help="sensor_mean_fdn_std: the curriculum held at teacher share 1; fdn_mean_zero_std: FDN's "
                        "mean with wrench_std 0, as the sensor runs saw it")
    p.add_argument("--out", default="outputs/rl_teacher_std_probe")
    p.add_argument("--sim-config", default=None, metavar="JSON", help=SIM_CONFIG_HELP)
    p.add_argument("--checkpoint", default="default", help="FDN checkpoint (name or directory) [default]")
    p.add_argument("--study", default="results/rl_study", type=Path,
                   help="committed RL study to compare with (its sensor, proprio and fdn runs) [results/rl_study]")
    args = p.parse_args()
    overrides = sim_overrides(args.sim_config)
    env = {"env_kwargs": {"sim_config": overrides}} if overrides else {}
    if args.checkpoint != "default":
        env["source_kwargs"] = {"forecaster": args.checkpoint}
    out = Path(args.out) / ("" if args.variant == "sensor_mean_fdn_std" else args.variant) / f"seed{args.seed}"
    if not (out / "run.json").is_file():
        if args.variant == "sensor_mean_fdn_std":
            # hold the teacher: a step schedule at 1.0 gives every episode the sensor's mean
            train_policy("ppo", "fdn", args.steps, args.seed, out, teacher="sensor", teacher_until=1.0,
                         teacher_schedule="step", progress_bar=False, **env)
        else:  # FDN's mean, valid and warm flags; wrench_std held at 0 (train-policy --no-wrench-std)
            train_policy("ppo", "fdn", args.steps, args.seed, out, progress_bar=False, wrench_std=False, **env)
    print(f"training return per {WINDOW // 1000}k-step window (steps {WINDOW // 1000}k ... {args.steps // 1000}k)")
    print(f"  {args.variant}, seed {args.seed}: {np.round(windows(out, args.steps), 0).tolist()}")
    for mode in ("sensor", "proprio", "fdn"):
        per_seed = {d.name: windows(d, args.steps) for d in sorted((args.study / mode).glob("seed*"))
                    if (d / "run.json").is_file()}  # finished runs only
        if f"seed{args.seed}" not in per_seed:
            print(f"  {mode:8s} {args.study / mode}: no finished run for seed {args.seed}")
            continue
        print(f"  {mode:8s} seeds mean: {np.round(np.mean(list(per_seed.values()), axis=0), 0).tolist()}  "
              f"(seed {args.seed}: {np.round(per_seed[f'seed{args.seed}'], 0).tolist()})")


if __name__ == "__main__":
    main()
