"""``fdn simulate-force``: a dataset of constant-force task records (``fdn_env/ForceGrinding-v0``).

    fdn simulate-force --out DIR [--episodes N] [--seconds S] [--seed K] [--workers W] [--no-progress]

Each record is one ForceGrinding-v0 episode driven by a randomised true-force PI controller with exploration noise
(see ``policies.force_data``), written as an episode file like ``fdn simulate`` writes them (``manifest.json``,
``summary.md``, spectrum figure), half ``soft`` and half ``stiff``, named ``force-soft-1`` ... Use it to train or
fine-tune an estimator for the force loop: ``fdn train --data DIR ...``.
"""

from __future__ import annotations

import argparse
import sys

from estimator.commands import cli_description

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "simulate-force",
        help="a dataset of constant-force task episodes (ForceGrinding-v0 under a randomised force controller)",
        description=cli_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--episodes", type=int, default=24, help="number of episodes, half per session (default 24)")
    parser.add_argument("--seconds", type=float, default=None, help="record length after the static phase, s "
                                                                      "(default 30)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: min(2, CPUs))")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(command="simulate-force")
    return parser


def run(args: argparse.Namespace) -> int:
    """Generate the dataset; returns 0 on success, 2 on a usage error."""
    from estimator.commands import count_noun
    from fdn_env.dataset_stats import format_summary
    from fdn_env.generate import EpisodeSpec, default_specs, generate_dataset
    from policies.force_data import simulate_force_episode

    try:
        base = default_specs(episodes=args.episodes, seconds=args.seconds, seed=args.seed)
    except ValueError as exc:
        print(f"fdn simulate-force: {exc}", file=sys.stderr)
        return 2
    specs = [EpisodeSpec(f"force-{s.name}", s.session, s.seed, s.seconds) for s in base]
    result = generate_dataset(args.out, specs, workers=args.workers, episode_fn=simulate_force_episode,
                              progress=not args.no_progress,
                              info={"command": "fdn simulate-force", "base_seed": args.seed, "task": "force_grinding"})
    print(f"wrote {count_noun(len(result.entries), 'episode')} ({result.robot_time_s:.1f} s of robot time) to "
          f"{result.directory} in {result.wall_s:.1f} s")
    if result.summary is not None:
        print(format_summary(result.summary))
    return 0
