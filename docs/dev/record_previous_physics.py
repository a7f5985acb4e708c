"""Record in committed RL runs that they ran on the physics before the drum-pose fix (session 18's flip).

    python docs/dev/record_previous_physics.py results/previous_physics/rl_study [--check]

Runs record the ``gym.make`` overrides and source keywords they were trained and evaluated with (``run.json``:
``env_kwargs``, ``source_kwargs``). Runs made while ``SimConfig.drum_position`` defaulted to ``"previous"`` recorded
``{}`` for the default simulator and no forecaster for the default estimator; once the defaults are the current
pose and the estimator trained on it, ``{}`` would name another simulator. This names the old ones explicitly:
``env_kwargs["sim_config"]["drum_position"] = "previous"`` and, for FDN-observing runs without a forecaster,
``source_kwargs["forecaster"] = "previous"`` (the shipped checkpoint of that physics), so ``fdn eval-policy``, the
study's ``--reevaluate`` / ``--deploy`` and ``fdn closed-loop --policies`` evaluate them on what they were trained
on. Idempotent; ``--check`` lists the files it would change and exits 1 if there are any. Each file is replaced
atomically.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from estimator.episodes import atomic_write_text


def recorded_previous(run: dict) -> dict:
    """``run`` (a ``run.json`` document) with the previous drum pose and, for FDN observations, estimator named."""
    out = json.loads(json.dumps(run))
    env_kwargs = out.setdefault("env_kwargs", {}) or {}
    sim_config = dict(env_kwargs.get("sim_config") or {})
    sim_config.setdefault("drum_position", "previous")
    env_kwargs["sim_config"] = sim_config
    out["env_kwargs"] = env_kwargs
    if out.get("obs") in ("fdn", "fused"):
        source_kwargs = dict(out.get("source_kwargs") or {})
        source_kwargs.setdefault("forecaster", "previous")
        out["source_kwargs"] = source_kwargs
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("studies", nargs="+", type=Path, help="study directories (every run.json below them)")
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a file would change")
    args = parser.parse_args(argv)
    changed = []
    for study in args.studies:
        if not study.is_dir():
            parser.error(f"{study}: not a directory")
        for path in sorted(study.rglob("run.json")):
            run = json.loads(path.read_text(encoding="utf-8"))
            new = recorded_previous(run)
            if new != run:
                changed.append(path)
                if not args.check:
                    atomic_write_text(path, json.dumps(new, indent=2) + "\n")
    verb = "would change" if args.check else "changed"
    print(f"{verb} {len(changed)} run.json file(s)")
    for path in changed:
        print(f"  {path}")
    return 1 if (args.check and changed) else 0


if __name__ == "__main__":
    sys.exit(main())
