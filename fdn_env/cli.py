"""The ``fdn`` command line: one entry point, one module per subcommand.

Each subcommand module exposes ``add_parser(subparsers)`` (registers its argparse sub-parser) and
``run(args) -> int``. Modules are imported only when the command line is built, and heavy imports (torch,
MuJoCo) happen inside ``run``, so ``fdn --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from estimator._version import __version__

#: subcommand name -> module implementing it (order = order in ``fdn --help``)
COMMANDS: dict[str, str] = {
    "demo": "fdn_env.commands.demo",
    "simulate": "fdn_env.commands.simulate",
    "dataset-stats": "fdn_env.commands.dataset_stats",
    "describe": "estimator.commands.describe",
    "train": "estimator.commands.train",
    "evaluate": "estimator.commands.evaluate",
    "benchmark": "estimator.commands.benchmark",
    "train-policy": "policies.commands.train_policy",
    "eval-policy": "policies.commands.eval_policy",
    "closed-loop": "policies.commands.closed_loop",
    "simulate-force": "policies.commands.simulate_force",
}


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="fdn",
        description="fdn-env: simulate hydraulic grinding, train the FDN wrench estimator, evaluate it.",
    )
    parser.add_argument("--version", action="version", version=f"fdn-env {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in COMMANDS.values():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and exc.name.startswith(module_name):
                continue  # subcommand not implemented in this build
            raise
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``fdn`` with ``argv`` (defaults to ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 0
    module = importlib.import_module(COMMANDS[args.command])
    return int(module.run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
