"""``fdn dataset-stats DIR [--json]``: Table-I-style summary of any episode dataset.

DIR may be a dataset directory (``manifest.json`` or ``*.episode.safetensors``), one episode file or an FDN
authors' npy layout root. Prints a Markdown table (or, with ``--json``, the summary as JSON without the spectrum).
``--figure PATH`` also saves the Fig.-5-style energy spectrum.
"""

from __future__ import annotations

import argparse
import json
import sys

from estimator.commands import cli_description


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``dataset-stats`` sub-parser."""
    parser = subparsers.add_parser(
        "dataset-stats",
        help="print a Table-I-style summary of an episode dataset",
        description=cli_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("dir", metavar="DIR", help="dataset directory, episode file or authors' npy layout root")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--figure", default=None, metavar="PATH", help="also save the energy spectrum figure")
    parser.add_argument("--spectrum-window", type=int, default=5000, help="spectrum window in samples (default 5000)")
    parser.set_defaults(command="dataset-stats")
    return parser


def run(args: argparse.Namespace) -> int:
    """Print the summary of ``args.dir``; returns 0, or 1 when the directory cannot be read."""
    from estimator.episodes import EpisodeFormatError
    from fdn_env.dataset_stats import dataset_summary, format_summary, plot_energy_spectrum, summary_without_spectrum
    from fdn_env.episode_sources import open_episodes

    try:
        episodes = open_episodes(args.dir)
        summary = dataset_summary((episodes[i] for i in range(len(episodes))), spectrum_window=args.spectrum_window)
    except (FileNotFoundError, EpisodeFormatError, ValueError) as exc:
        print(f"fdn dataset-stats: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary_without_spectrum(summary), indent=1))
    else:
        print(format_summary(summary))
    if args.figure:
        path = plot_energy_spectrum(summary, args.figure)
        print(f"figure: {path}", file=sys.stderr if args.json else sys.stdout)
    return 0
