"""``fdn demo``: the README's main job on the embedded default.

1. simulate the default dataset (the paper's layout: 6 soft + 6 stiff episodes, seeded) and print its
   Table-I-style summary (skipped when the output directory already holds the same dataset);
2. train FDN with the ``quick`` profile on the paper's episode split (``--skip-train``: use ``--checkpoint``,
   default the shipped ``default`` checkpoint, instead);
3. print the test metrics (wRMSE, pRMSE, CRPS at 100 ms and 1,000 ms) and write a reconstruction figure;
4. end in the loop: a small closed-loop comparison on ``fdn_env/ForceGrinding-v0`` — the impedance controller fed by
   the true sensor, FDN, FDN + model observer (Kalman-fused), the observer alone, and open loop — over a few short
   seeded episodes of both sessions (``fdn closed-loop`` for the full study); prints the table and the figure paths.

Every metric table is followed by a line saying what each metric means and which direction is better.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from estimator.commands import cli_description, count_noun

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "demo",
        help="main job: simulate the default dataset, train FDN (quick profile), print test metrics",
        description=cli_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--out", type=Path, default=Path("outputs/demo"), help="output directory (default: %(default)s)"
    )
    parser.add_argument("--seed", type=int, default=0, help="base seed of the dataset and of training (default: 0)")
    parser.add_argument("--episodes", type=int, default=None, help="episodes to simulate (default: 12, as the paper)")
    parser.add_argument("--seconds", type=float, default=None, help="fixed episode duration, s (default: the plan)")
    parser.add_argument("--workers", type=int, default=None, help="simulation processes (default: up to 2)")
    parser.add_argument(
        "--profile", default="quick", choices=["quick", "paper"], help="training profile (default: %(default)s)"
    )
    parser.add_argument("--regenerate", action="store_true", help="simulate again even if the dataset exists")
    parser.add_argument("--skip-train", action="store_true",
                        help="do not train; the closed loop uses --checkpoint (default: the shipped checkpoint)")
    parser.add_argument("--checkpoint", default="default",
                        help="FDN checkpoint for the closed loop with --skip-train (default: %(default)s)")
    parser.add_argument("--skip-loop", action="store_true", help="stop before the closed-loop comparison")
    parser.add_argument("--loop-episodes", type=int, default=2,
                        help="closed-loop episodes per session (default: %(default)s; fdn closed-loop runs 10)")
    parser.add_argument("--loop-seconds", type=float, default=6.0,
                        help="feed phase per closed-loop episode, s (default: %(default)s)")
    return parser


DATASET_LEGEND = (
    "Columns: Duration / In-contact = episode time and time the drum is in the material [s]; Samples = 100 Hz "
    "samples; max abs f / m = largest force / torque component over the episode (axis) [N] / [Nm]; d_x / d_z = "
    "traverse length / cut depth [mm]; E[v_x] = mean feed velocity [mm/s]. Descriptive (no better direction): "
    "compare them with the paper's ranges (README fidelity table)."
)
FDN_LEGEND = (
    "Metrics: wRMSE = RMSE of the windowed RMS of the high-frequency (> 1 Hz) parts, the vibration amplitude "
    "[N|Nm]; pRMSE = RMSE of the 1 Hz trends [N|Nm]; CRPS = continuous ranked probability score of the predictive "
    "distribution [N|Nm] — all lower is better; the constant predictor (training mean/std) is the reference an "
    "estimator must beat."
)


def _fdn_table(metrics: dict) -> str:
    """FDN vs the constant predictor per delay (All channels) from ``metrics.json``."""
    lines = ["| t_delay | predictor | wRMSE [N|Nm] | pRMSE [N|Nm] | CRPS [N|Nm] |", "|---|---|---|---|---|"]
    for ms, rep in metrics.get("model", {}).items():
        const = metrics.get("constant_baseline", {}).get(ms, {})
        for who, r in (("FDN", rep), ("constant", const)):
            if r:
                lines.append(f"| {ms} ms | {who} | {r['wrmse']['All']:.2f} | {r['prmse']['All']:.2f} | "
                             f"{r['crps']['All']:.2f} |")
    return "\n".join(lines)


def _closed_loop(args: argparse.Namespace, checkpoint: str) -> None:
    from policies.closed_loop import ClosedLoopConfig, format_table, metric_legend, run_closed_loop, summarise_rows

    loop_dir = args.out / "closed_loop"
    cfg = ClosedLoopConfig(rows=("sensor", "fdn", "fused", "observer", "open_loop"), episodes=args.loop_episodes,
                           seed0=args.seed, episode_seconds=args.loop_seconds, checkpoint=str(checkpoint))
    print(f"[4/4] closed loop on fdn_env/ForceGrinding-v0: impedance controller with sensor / FDN / FDN-fused / "
          f"observer, and open loop; {cfg.episodes} x {cfg.episode_seconds:g} s episodes per session")
    results = run_closed_loop(cfg, loop_dir)
    print(format_table(summarise_rows(results)))
    print(metric_legend())
    print(f"      table: {loop_dir}/closed_loop.md, {loop_dir}/closed_loop.csv; figures (force traces with each "
          f"source's ±3σ band): {loop_dir}/figures/; full study: fdn closed-loop --checkpoint {checkpoint}")


def _existing_dataset_matches(directory: Path, specs: list) -> bool:
    """True when ``directory`` holds a complete dataset generated from exactly ``specs`` by this simulator build."""
    from dataclasses import asdict

    from fdn_env.generate import simulator_fingerprint

    manifest = directory / "manifest.json"
    if not manifest.is_file():
        return False
    try:
        document = json.loads(manifest.read_text(encoding="utf-8"))
    except json.JSONDecodeError:
        return False
    info = document.get("info", {})
    same_build = info.get("simulator_fingerprint") == simulator_fingerprint()
    return same_build and info.get("specs") == [asdict(s) for s in specs] and all(
        (directory / e["file"]).is_file() for e in document.get("episodes", [])
    )


def run(args: argparse.Namespace) -> int:
    from fdn_env.dataset_stats import format_summary
    from fdn_env.generate import default_specs, generate_dataset

    out: Path = args.out
    data_dir = out / "data"
    specs = default_specs(episodes=args.episodes, seconds=args.seconds, seed=args.seed)
    t0 = time.perf_counter()
    if not args.regenerate and _existing_dataset_matches(data_dir, specs):
        from estimator.episodes import load_dataset
        from fdn_env.dataset_stats import dataset_summary

        print(f"[1/4] reusing the dataset in {data_dir} (pass --regenerate to simulate again)")
        summary = dataset_summary(load_dataset(data_dir, cache_size=1))
    else:
        print(f"[1/4] simulating {count_noun(len(specs), 'episode')} into {data_dir}")
        result = generate_dataset(data_dir, specs, workers=args.workers)
        summary = result.summary
        print(f"      {result.robot_time_s / 60:.1f} min of robot time in {result.wall_s / 60:.1f} min wall time")
    print(format_summary(summary))
    print(DATASET_LEGEND)
    print(f"      dataset summary, spectrum figure: {data_dir}/summary.md, {data_dir}/energy_spectrum.png")
    if args.skip_train:
        if not args.skip_loop:
            _closed_loop(args, args.checkpoint)
        print(f"done in {(time.perf_counter() - t0) / 60:.1f} min")
        return 0

    from estimator.train import TrainConfig, train

    print(f"[2/4] training FDN ({args.profile} profile)")
    cfg = TrainConfig.from_profile(args.profile, data_dir=str(data_dir), out_dir=str(out / "fdn"), seed=args.seed)
    result = train(cfg)
    if result.metrics:
        print("[3/4] FDN test metrics (All channels; per-channel tables above and in metrics.json)")
        print(_fdn_table(result.metrics))
        print(FDN_LEGEND)
    print("      test metrics written to", out / "fdn" / "metrics.json")
    print(f"      checkpoint: {result.checkpoint}")
    print(f"      reconstruction figure: {out / 'fdn' / 'reconstruction.png'}")
    if not args.skip_loop:
        _closed_loop(args, str(result.checkpoint))
    print(f"done in {(time.perf_counter() - t0) / 60:.1f} min")
    return 0
