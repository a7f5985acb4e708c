"""``fdn benchmark``: the paper's comparative study (Tables II-V, calibration, latency) on a dataset.

    fdn benchmark --data DIR --out DIR [--profile quick|standard|budget|paper|PROFILE.yaml] [--estimate-only]
                  [--threads N] [--device cuda] [--no-progress] [--report-only]

Trains (or loads from OUT) FDN, the ten baselines and the Table V ablations over the profile's seeds, scores the
whole test episodes with the paper's metrics and writes ``OUT/results.md`` (+ CSV tables, figures). A time
estimate measured on this machine is printed before it starts. Resumable: run the same command again after an
interruption and finished (model, seed) entries are skipped.
"""

from __future__ import annotations

import argparse

from estimator.commands import cli_description


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``benchmark`` sub-parser."""
    parser = subparsers.add_parser("benchmark", help="train and score FDN, the baselines and the ablations "
                                   "(paper Tables II-V)", description=cli_description(__doc__),
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", required=True, help="dataset directory (manifest.json + episode files)")
    parser.add_argument("--out", required=True, help="results directory (resumed if it holds the same benchmark)")
    parser.add_argument("--profile", default="quick",
                        help="quick (about 30 min here), standard (about 2 h here), budget (5 models and 2 "
                             "ablations at 3.3x the steps, about 1.3 h here), paper (the authors' schedule, for a "
                             "GPU) or a profile YAML (default quick)")
    parser.add_argument("--estimate-only", action="store_true", help="print the time estimate and stop")
    parser.add_argument("--report-only", action="store_true", help="rewrite the report from the finished entries")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    parser.add_argument("--device", default="cpu", help="torch device of the training steps, e.g. cuda (default cpu; "
                        "scoring always runs on the CPU)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars or console log lines")
    parser.set_defaults(command="benchmark")
    return parser


def run(args: argparse.Namespace) -> int:
    """Run (or resume) the benchmark and print where the report is."""
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    from estimator.benchmark import run_benchmark, write_report

    if args.report_only:
        print(f"report: {write_report(args.out)}")
        return 0
    out = run_benchmark(args.data, args.out, args.profile, progress=not args.no_progress,
                        estimate_only=args.estimate_only, device=args.device)
    if out["report"] is not None:
        print(f"report: {out['report']}")
    return 0
