"""``fdn eval-policy``: the seeded evaluation table of a run trained by ``fdn train-policy``.

    fdn eval-policy DIR [--episodes N] [--seed S] [--best] [--source fdn|sensor|delayed|fused|observer]

Runs N episodes (seeds S .. S+N-1, default S = 1000000, disjoint from training) with the deterministic policy and
writes DIR/eval.md and DIR/eval.csv: per episode the return, the RMS and max normal-force error (in contact), the
time above the force limit, the material removed and the RMS depth error, then mean ± std; and the learning curve
DIR/learning_curve.png. ``--source`` runs the policy on another wrench source than the one it was trained on (e.g.
trained on the privileged sensor, run on the FDN estimate; table DIR/eval_on_<source>.*).
"""

from __future__ import annotations

import argparse
import sys

from estimator.commands import cli_description, count_noun


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``eval-policy`` sub-parser."""
    parser = subparsers.add_parser(
        "eval-policy",
        help="evaluate a trained policy on seeded episodes (Markdown + CSV table, learning curve)",
        description=cli_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run_dir", metavar="DIR", help="run directory of fdn train-policy")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes (default: 10)")
    parser.add_argument("--seed", type=int, default=1_000_000, help="first episode seed (default: 1000000)")
    parser.add_argument("--best", action="store_true", help="evaluate best/best_model.zip instead of model.zip")
    from policies.sb3 import OBS_MODES

    parser.add_argument("--source", default=None, choices=[m for m in OBS_MODES if m != "proprio"],
                        help="run the policy on this wrench source instead of the one it was trained on")
    parser.set_defaults(command="eval-policy")
    return parser


def run(args: argparse.Namespace) -> int:
    """Evaluate ``args.run_dir``; returns 0 on success, 2 on a usage error."""
    if args.episodes <= 0:
        print(f"fdn eval-policy: --episodes must be > 0, got {args.episodes}", file=sys.stderr)
        return 2
    from policies.force_eval import METRIC_COLUMNS, summarise
    from policies.sb3 import eval_table_name, evaluate_run

    try:
        rows = evaluate_run(args.run_dir, episodes=args.episodes, seed=args.seed, best=args.best, source=args.source)
    except (FileNotFoundError, KeyError, ValueError, RuntimeError) as exc:
        print(f"fdn eval-policy: {exc}", file=sys.stderr)
        return 2
    stats = summarise(rows)
    n = len(rows)
    on = f" on the {args.source} source" if args.source else ""
    print(f"{args.run_dir}{on}: {count_noun(n, 'episode')} (seeds {args.seed}..{args.seed + n - 1})")
    for col in METRIC_COLUMNS:
        print(f"  {col:24s} {stats[col + '_mean']:10.4g} ± {stats[col + '_std']:.3g}")
    print("  (return: higher is better; force errors, time over the limit, depth error: lower is better)")
    name = eval_table_name(args.best, args.source)
    print(f"table: {args.run_dir}/{name}.md, {args.run_dir}/{name}.csv; curve: {args.run_dir}/learning_curve.png")
    return 0
