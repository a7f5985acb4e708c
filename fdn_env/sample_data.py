"""The small simulated sample episode shipped as package data (the default source of ``GrindingReplay-v0``).

``gymnasium.make("fdn_env/GrindingReplay-v0")`` with no ``source`` replays :data:`SAMPLE_EPISODE`: a
:data:`SAMPLE_SECONDS` s slot-start episode of the simulator (``fdn_env.dataset.simulate_episode``, session
:data:`SAMPLE_SESSION`, seed :data:`SAMPLE_SEED`): the static phase, then the drum cutting. Regenerate it (after a
change of the physics) with one command::

    python -m fdn_env.sample_data            # rewrites fdn_env/samples/sample_episode.episode.safetensors

(``--seconds``, ``--seed``, ``--session``, ``--out`` change it; the defaults are what is shipped).
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["SAMPLE_EPISODE", "SAMPLE_SECONDS", "SAMPLE_SEED", "SAMPLE_SESSION", "generate_sample_episode"]

#: the shipped sample episode file
SAMPLE_EPISODE = Path(__file__).resolve().parent / "samples" / "sample_episode.episode.safetensors"
SAMPLE_SECONDS = 25.0
SAMPLE_SEED = 2026
SAMPLE_SESSION = "soft"


def generate_sample_episode(
    path: str | Path = SAMPLE_EPISODE,
    seconds: float = SAMPLE_SECONDS,
    seed: int = SAMPLE_SEED,
    session: str = SAMPLE_SESSION,
) -> Path:
    """Simulate the sample episode (slot start) and write it to ``path``; returns the path written."""
    from estimator.episodes import save_episode
    from fdn_env.dataset import simulate_episode

    episode = simulate_episode(seed, session, seconds=seconds, params={"start": "slot"})
    episode.metadata["name"] = "sample_episode"
    return save_episode(episode, path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Regenerate the sample episode replayed by GrindingReplay-v0.")
    parser.add_argument("--out", default=str(SAMPLE_EPISODE), help="output episode file [the package-data file]")
    parser.add_argument("--seconds", type=float, default=SAMPLE_SECONDS, help="episode length, s")
    parser.add_argument("--seed", type=int, default=SAMPLE_SEED, help="episode seed")
    parser.add_argument("--session", default=SAMPLE_SESSION, choices=("soft", "stiff"))
    args = parser.parse_args(argv)
    path = generate_sample_episode(args.out, args.seconds, args.seed, args.session)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
