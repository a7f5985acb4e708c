"""Install a trained checkpoint as a shipped one: ``python -m estimator.weights install CKPT [--name default]``.

Copies the checkpoint directory ``CKPT`` (written by ``fdn train``) into ``estimator/weights/<name>/`` without its
optimizer state (:func:`estimator.checkpoint.export_checkpoint`), re-sealed and validated, and prints its size.
"""

from __future__ import annotations

import argparse
import shutil
import sys

from estimator.weights import CHECKPOINT_NAMES


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m estimator.weights", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    install = sub.add_parser("install", help="install CKPT as a shipped checkpoint")
    install.add_argument("checkpoint", help="checkpoint directory written by fdn train")
    install.add_argument("--name", default="default", choices=sorted(CHECKPOINT_NAMES), help="shipped name")
    args = parser.parse_args(argv)
    from estimator.checkpoint import export_checkpoint

    target = CHECKPOINT_NAMES[args.name]
    staging = target.with_name(f".{target.name}.staging")
    shutil.rmtree(staging, ignore_errors=True)
    export_checkpoint(args.checkpoint, staging)
    shutil.rmtree(target, ignore_errors=True)
    staging.rename(target)
    size = sum(p.stat().st_size for p in target.iterdir())
    print(f"installed {args.checkpoint} as {args.name!r} in {target} ({size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
