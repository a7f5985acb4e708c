"""``fdn closed-loop``: the impedance controller with every wrench source on ``fdn_env/ForceGrinding-v0``.

Runs each row (true sensor, sensor delayed 100 ms, FDN, FDN + observer fused, observer only, any other registered
source, open loop, and trained SB3 policies with ``--policies DIR``) over seeded episodes of both sessions and writes
``closed_loop.md`` / ``.csv`` (RMS and max normal-force error, time over the force limit, material removed, depth
error, NIS of the fused filter, wall time per simulated time), ``episodes.csv``, per-episode results (resumable),
``config.json`` (arguments + code version) and force-trace figures with each source's ±3σ band. See
:mod:`policies.closed_loop`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from estimator.commands import cli_description
from fdn_env.commands import SIM_CONFIG_HELP, sim_overrides

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "closed-loop",
        help="closed-loop force control with each wrench source (sensor, delayed, FDN, fused, observer, open loop)",
        description=cli_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--out", type=Path, default=Path("outputs/closed_loop"),
                        help="results dir (default: %(default)s)")
    parser.add_argument("--rows", nargs="+", default=None,
                        help="rows: sensor delayed fdn fused observer open_loop or any registered source name "
                             "(default: those six)")
    parser.add_argument("--sessions", nargs="+", default=["soft", "stiff"], choices=["soft", "stiff"])
    parser.add_argument("--episodes", type=int, default=10, help="seeded episodes per session (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="first seed (default: %(default)s)")
    parser.add_argument("--seconds", type=float, default=None, help="feed phase per episode, s (env default)")
    parser.add_argument("--checkpoint", default="default", help="FDN checkpoint directory or 'default'")
    parser.add_argument("--baseline", default=None,
                        help="checkpoint of an estimator baseline (e.g. the best of fdn benchmark): adds a row")
    parser.add_argument("--horizon", type=float, default=0.1,
                        help="FDN forecast horizon used, s (default: %(default)s)")
    parser.add_argument("--fused-primary", default="fdn", help="source the fused row fuses with the observer")
    parser.add_argument("--policies", default=None,
                        help="a fdn train-policy run directory, or a directory of them, to add as rows")
    parser.add_argument("--dropout-at", type=float, default=None, help="estimator dropout start, s (none)")
    parser.add_argument("--dropout-s", type=float, default=0.5, help="dropout length, s (default: %(default)s)")
    parser.add_argument("--dropout-mode", default="nan", choices=["nan", "missing", "raise"])
    parser.add_argument("--gains", default=None, help='JSON of impedance gain overrides, e.g. \'{"ki": 1e-4}\'')
    parser.add_argument("--fusion", default=None,
                        help='JSON of FusionConfig overrides, e.g. \'{"std_inflation": 1.0}\'')
    parser.add_argument("--figures", type=int, default=1, help="episodes per session with a trace figure")
    parser.add_argument("--actuation-signal", default="differential", choices=["differential", "load"],
                        help="what the env's J2-J4 pressure channels report: differential (the paper's Δp) or load "
                             "(chamber transducers; the observer reads it, the fused bias state moves to the "
                             "learned primary; checkpoints must be trained on it) (default: %(default)s)")
    parser.add_argument("--sim-config", default=None, metavar="JSON", help=SIM_CONFIG_HELP)
    parser.add_argument("--no-resume", action="store_true", help="recompute episodes already in --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def run(args: argparse.Namespace) -> int:
    from policies.closed_loop import (
        DEFAULT_ROWS,
        ClosedLoopConfig,
        format_rl_modes,
        format_table,
        metric_legend,
        run_closed_loop,
        summarise_rl_modes,
        summarise_rows,
    )

    try:
        overrides = sim_overrides(args.sim_config, args.actuation_signal)
    except ValueError as exc:
        print(f"fdn closed-loop: --sim-config: {exc}", file=sys.stderr)
        return 2
    cfg = ClosedLoopConfig(
        rows=tuple(args.rows or DEFAULT_ROWS), sessions=tuple(args.sessions), episodes=args.episodes,
        seed0=args.seed, episode_seconds=args.seconds, checkpoint=args.checkpoint, fdn_horizon_s=args.horizon,
        fused_primary=args.fused_primary, baseline_checkpoint=args.baseline,
        policies_dir=args.policies, dropout_at_s=args.dropout_at, dropout_s=args.dropout_s,
        dropout_mode=args.dropout_mode, gains=json.loads(args.gains) if args.gains else {},
        fusion=json.loads(args.fusion) if args.fusion else {},
        figure_episodes=args.figures, actuation_signal=args.actuation_signal,
        env_kwargs={"sim_config": overrides} if overrides else {},
    )
    results = run_closed_loop(cfg, args.out, progress=not args.no_progress, resume=not args.no_resume)
    print(format_table(summarise_rows(results)))
    modes = summarise_rl_modes(results)
    if modes["modes"]:
        print()
        print(format_rl_modes(modes))
    print(metric_legend())
    print(f"results: {args.out}/closed_loop.md, {args.out}/closed_loop.csv; figures: {args.out}/figures/")
    return 0
