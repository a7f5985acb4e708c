"""``fdn describe``: print the FDN architecture summary and its parameter count.

    fdn describe [--config YAML] [--ablation NAME]

Without ``--config`` the shipped paper-faithful config (``configs/estimator/fdn.yaml``) is used; the authors'
count for n = 6 is 1,950,178 parameters.
"""

from __future__ import annotations

import argparse

from estimator.commands import cli_description


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``describe`` sub-parser."""
    parser = subparsers.add_parser("describe", help="print the FDN modules and parameter count",
                                   description=cli_description(__doc__),
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="estimator/fdn.yaml", metavar="YAML",
                        help="FDN config (shipped name or path; default estimator/fdn.yaml)")
    parser.add_argument("--ablation", default="full", help="Table V ablation applied on top (default full)")
    parser.set_defaults(command="describe")
    return parser


def run(args: argparse.Namespace) -> int:
    """Print :func:`estimator.models.fdn.describe` for the config."""
    from estimator.models.fdn import describe
    from estimator.models.fdn_config import ABLATIONS, FDNConfig

    if args.ablation not in ABLATIONS:
        raise SystemExit(f"fdn describe: unknown ablation {args.ablation!r}; expected one of {sorted(ABLATIONS)}")
    base = FDNConfig.from_yaml(args.config)
    config = FDNConfig.from_dict({**base.to_dict(), **ABLATIONS[args.ablation]}, source=str(args.config))
    print(describe(config))
    return 0
