"""``fdn demo``: the README's main job on the embedded default.

1. simulate the default dataset (the paper's layout: 6 soft + 6 stiff episodes, seeded) and print its
   Table-I-style summary (skipped when the output directory already holds the same dataset);
2. train FDN with the ``quick`` profile on the paper's episode split;
3. print the test metrics (wRMSE, pRMSE, CRPS at 100 ms and 1,000 ms) and write a reconstruction figure.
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
    parser.add_argument("--skip-train", action="store_true", help="only simulate and summarise the dataset")
    return parser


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

        print(f"[1/3] reusing the dataset in {data_dir} (pass --regenerate to simulate again)")
        summary = dataset_summary(load_dataset(data_dir, cache_size=1))
    else:
        print(f"[1/3] simulating {count_noun(len(specs), 'episode')} into {data_dir}")
        result = generate_dataset(data_dir, specs, workers=args.workers)
        summary = result.summary
        print(f"      {result.robot_time_s / 60:.1f} min of robot time in {result.wall_s / 60:.1f} min wall time")
    print(format_summary(summary))
    print(f"      dataset summary, spectrum figure: {data_dir}/summary.md, {data_dir}/energy_spectrum.png")
    if args.skip_train:
        return 0

    from estimator.train import TrainConfig, train

    print(f"[2/3] training FDN ({args.profile} profile)")
    cfg = TrainConfig.from_profile(args.profile, data_dir=str(data_dir), out_dir=str(out / "fdn"), seed=args.seed)
    result = train(cfg)
    print("[3/3] test metrics written to", out / "fdn" / "metrics.json")
    print(f"      checkpoint: {result.checkpoint}")
    print(f"      reconstruction figure: {out / 'fdn' / 'reconstruction.png'}")
    print(f"done in {(time.perf_counter() - t0) / 60:.1f} min")
    return 0
