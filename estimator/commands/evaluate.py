"""``fdn evaluate``: evaluate a checkpoint on the test split of a dataset.

    fdn evaluate CKPT --data DIR [--out DIR] [--test NAME ...] [--delays-ms 100 1000] [--json]

The test split is the one stored in the checkpoint (its training run's split), else ``--test``, else the paper's
rule. Prints wRMSE / pRMSE / CRPS at each t_delay for the model and for the constant predictor (training mean
and std); with ``--out`` also writes ``metrics.json`` and ``reconstruction.png``.
"""

from __future__ import annotations

import argparse

from estimator.commands import cli_description


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``evaluate`` sub-parser."""
    parser = subparsers.add_parser("evaluate", help="test metrics of a checkpoint (wRMSE, pRMSE, CRPS)",
                                   description=cli_description(__doc__),
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint", metavar="CKPT", help="checkpoint directory (e.g. OUT/checkpoints/E5)")
    parser.add_argument("--data", required=True, help="dataset directory")
    parser.add_argument("--out", default=None, help="write metrics.json and reconstruction.png here")
    parser.add_argument("--test", nargs="+", default=None, metavar="NAME", help="test episode names")
    parser.add_argument("--delays-ms", nargs="+", type=int, default=[100, 1000],
                        help="t_delay values in ms (default: 100 1000)")
    parser.add_argument("--batch-size", type=int, default=512, help="windows per forward pass (default: 512)")
    parser.add_argument("--segment-s", type=float, default=None,
                        help="score only the centred S seconds of each test episode (default: everything)")
    parser.add_argument("--all-horizons", action="store_true",
                        help="also score every horizon step 1..T on the normalised scale (paper Table V protocol)")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(command="evaluate")
    return parser


def run(args: argparse.Namespace) -> int:
    """Evaluate and print."""
    import json

    from estimator.evaluate import evaluate_checkpoint

    result = evaluate_checkpoint(args.checkpoint, args.data, test_episodes=args.test, delays_ms=args.delays_ms,
                                 batch_size=args.batch_size, out_dir=args.out, progress=not args.no_progress,
                                 segment_s=args.segment_s, all_horizons=args.all_horizons)
    print(json.dumps(result.to_dict(), indent=1) if args.json else result.summary())
    return 0
