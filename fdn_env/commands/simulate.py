"""``fdn simulate``: generate a simulated episode dataset (default: the paper's 6 soft + 6 stiff layout).

    fdn simulate --out DIR [--episodes N] [--session soft|stiff] [--seconds S] [--seed K] [--workers W]
                 [--backend process|ray] [--actuation-signal differential|load] [--sim-config JSON]
                 [--video PATH] [--video-seconds S] [--no-progress] [--no-summary]

Without ``--seconds`` the episode durations follow the scripted operator's plan (150-600 s). Writes the episode
files, ``manifest.json``, ``summary.json``/``summary.md`` (Table-I-style summary and band energy shares) and
``energy_spectrum.png`` into DIR, and prints the summary. ``--video PATH`` also writes a short MP4/GIF of the first
episode's seed and session (``MUJOCO_GL=egl`` headless). ``--backend ray`` runs the episodes as Ray tasks (on the
cluster ``RAY_ADDRESS`` names, else on a local Ray instance) and writes the same files as the default process pool.
``--sim-config`` (a JSON object of ``fdn_env.sim.SimConfig`` fields, e.g. ``'{"drum_position": "previous"}'``)
simulates every episode with those fields changed; the manifest records them.
"""

from __future__ import annotations

import argparse
import os
import sys

from estimator.commands import cli_description, count_noun
from fdn_env.commands import SIM_CONFIG_HELP, sim_overrides


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``simulate`` sub-parser."""
    parser = subparsers.add_parser(
        "simulate",
        help="generate a simulated episode dataset with a summary (default: 6 soft + 6 stiff episodes)",
        description=cli_description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--episodes", type=int, help="number of episodes (default 12; 6 with --session)")
    parser.add_argument("--session", choices=("soft", "stiff"), default=None, help="one session only (default: both)")
    parser.add_argument("--seconds", type=float, default=None, help="fixed episode duration in s (default: the plan's)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    parser.add_argument(
        "--workers", type=int, default=None,
        help="worker processes (default: min(2, CPUs)); with --backend ray: most episodes in flight at once "
        "(default: the Ray cluster's CPUs)",
    )
    parser.add_argument(
        "--backend", choices=("process", "ray"), default="process",
        help="run the episodes in a local process pool (default) or as Ray tasks (needs the 'ray' extra; uses the "
        "cluster RAY_ADDRESS names, else starts a local Ray instance); the files are identical",
    )
    parser.add_argument(
        "--actuation-signal", choices=("differential", "load"), default="differential",
        help="what the J2-J4 pressure channels u record: differential pressure p_A - p_B (default, as in the paper) "
        "or the load pressure p_A - (A_B/A_A) p_B from two chamber transducers (the cylinders' force / A_A)",
    )
    parser.add_argument(
        "--sim-config", default=None, metavar="JSON",
        help=SIM_CONFIG_HELP,
    )
    parser.add_argument("--video", default=None, metavar="PATH", help="also write a short .mp4 or .gif of an episode")
    parser.add_argument("--video-seconds", type=float, default=10.0, help="video length in s (default 10)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-summary", action="store_true", help="skip the dataset summary")
    parser.set_defaults(command="simulate")
    return parser


def run(args: argparse.Namespace) -> int:
    """Generate the dataset described by ``args``; returns 0 on success, 2 on a usage error."""
    if args.video:
        os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports MuJoCo: headless offscreen rendering
    import importlib.util

    from fdn_env.dataset_stats import format_summary
    from fdn_env.generate import default_specs, generate_dataset

    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        print('fdn simulate: --backend ray needs Ray: pip install "fdn-env[ray]"', file=sys.stderr)
        return 2

    try:
        specs = default_specs(episodes=args.episodes, session=args.session, seconds=args.seconds, seed=args.seed)
    except ValueError as exc:
        print(f"fdn simulate: {exc}", file=sys.stderr)
        return 2
    try:
        overrides = sim_overrides(args.sim_config, args.actuation_signal)
    except ValueError as exc:
        print(f"fdn simulate: --sim-config: {exc}", file=sys.stderr)
        return 2
    episode_fn = None
    if overrides:
        import functools

        from fdn_env.dataset import simulate_episode

        episode_fn = functools.partial(simulate_episode, config=overrides)
    result = generate_dataset(
        args.out,
        specs,
        workers=args.workers,
        episode_fn=episode_fn,
        progress=not args.no_progress,
        summary=not args.no_summary,
        info={"command": "fdn simulate", "base_seed": args.seed,
              "actuation_signal": overrides.get("actuation_signal", args.actuation_signal),
              **({"sim_config": overrides} if overrides else {})},
        backend=args.backend,
    )
    print(
        f"wrote {count_noun(len(result.entries), 'episode')} ({result.robot_time_s:.1f} s of robot time) to "
        f"{result.directory} in {result.wall_s:.1f} s with {count_noun(result.workers, 'worker')} ({args.backend} "
        "backend)"
    )
    if result.summary is not None:
        print(format_summary(result.summary))
        print(f"summary: {result.summary_paths['markdown']}, figure: {result.summary_paths['figure']}")
    if args.video:
        from fdn_env.video import record_episode_video

        path = record_episode_video(
            args.video, session=specs[0].session, seed=specs[0].seed, seconds=args.video_seconds
        )
        print(f"video: {path}")
    return 0
