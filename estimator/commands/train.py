"""``fdn train``: train FDN (or a baseline) on a dataset of episode records.

    fdn train --data DIR --out DIR [--profile quick|paper] [--model NAME] [--config YAML] [--seed K]
              [--resume CKPT] [--init CKPT] [--ablation NAME] [--epochs N] [--threads N] [--no-progress]

The profile (``configs/estimator/train_<profile>.yaml``) gives the defaults: ``quick`` (the default, minutes on a
CPU) or ``paper`` (the authors' schedule, ~19k steps: hours on a GPU-less machine). The measured samples/s and the
remaining training time are printed after the first steps. ``--model`` picks a baseline (minn, rbf, gpr, lstm,
cnn, lstm_ed, transformer, patchtst, patchtst_gaussian, itransformer; default fdn). ``--config`` is a YAML file of
``TrainConfig`` overrides; the flags override both. Writes ``checkpoints/E<k>/`` (one per epoch),
``tb/`` (TensorBoard), ``metrics.json`` and ``reconstruction.png`` into ``--out`` and prints the test metrics.
``--init CKPT`` fine-tunes (transfer): FDN starts from that checkpoint's weights (``default`` = the shipped one) and
keeps its model config and normalisation statistics; e.g. adapting the shipped estimator to the constant-force
task's records (``configs/estimator/train_finetune_force.yaml``).
"""

from __future__ import annotations

import argparse

from estimator.commands import cli_description


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``train`` sub-parser."""
    parser = subparsers.add_parser("train", help="train FDN or a baseline on episode records (quick or paper profile)",
                                   description=cli_description(__doc__),
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", required=True, help="dataset directory (manifest.json + episode files)")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--profile", choices=("quick", "paper"), default="quick",
                        help="training profile: quick (minutes on a CPU) or paper (the authors' schedule, hours "
                             "without a GPU) (default quick)")
    parser.add_argument("--model", default=None,
                        help="fdn or a baseline: minn, rbf, gpr, lstm, cnn, lstm_ed, transformer, patchtst, "
                             "patchtst_gaussian, itransformer (default fdn)")
    parser.add_argument("--config", default=None, metavar="YAML", help="YAML file of TrainConfig overrides")
    parser.add_argument("--seed", type=int, default=None, help="seed (default: the profile's, 0)")
    parser.add_argument("--resume", default=None, metavar="CKPT", help="checkpoint directory to resume from")
    parser.add_argument("--init", default=None, metavar="CKPT",
                        help="fine-tune: start from this FDN checkpoint's weights and statistics ('default' = shipped)")
    parser.add_argument("--ablation", default=None, help="Table V ablation, e.g. wo_reshead, wo_fef (default full)")
    parser.add_argument("--epochs", type=int, default=None, help="override the number of epochs")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars or log lines")
    parser.set_defaults(command="train")
    return parser


def run(args: argparse.Namespace) -> int:
    """Build the TrainConfig from profile + YAML + flags and train."""
    from estimator.train import TrainConfig, train

    cfg = TrainConfig.from_profile(
        args.profile, args.config, data_dir=args.data, out_dir=args.out, seed=args.seed, ablation=args.ablation,
        model=args.model, init_checkpoint=args.init,
        epochs=args.epochs, num_threads=args.threads, progress=False if args.no_progress else None,
    )
    result = train(cfg, resume=args.resume)
    print(f"done: {result.checkpoint}")
    return 0
