"""Where the sub-1 Hz energy of the in-plane wrench (fx, fz, my) of an operator episode comes from (session 9).

    PYTHONPATH=. python docs/dev/issue7_lf_budget.py [--seed 0] [--episodes soft-1 stiff-1] [--params JSON]
        [--scale JSON] [--config JSON]

For each named episode of the default dataset of ``--seed`` (candidate changes as in ``issue7_candidate.py``), the
processed wrench channel is split at 1 Hz (4th-order Butterworth, zero phase) and printed: the LF / HF share of its
variance, the traverse's mean (relative to the episode mean), slow (LF) and fast (HF) standard deviation, the
plunge's mean and LF standard deviation, and the share of the LF variance that is the traverse's own slow drift
(the rest is the plunge and the contact on/off envelope of the static, approach, retract and hold phases). N, Nm.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from scipy import signal

sys.path.insert(0, str(Path(__file__).parent))
import issue7_candidate as candidate  # noqa: E402

from fdn_env import dataset  # noqa: E402
from fdn_env.dataset_stats import processed_wrench  # noqa: E402
from fdn_env.generate import default_specs  # noqa: E402
from fdn_env.operator import PHASES  # noqa: E402


def budget(spec) -> str:
    ep = dataset.simulate_episode(seed=spec.seed, session=spec.session, seconds=spec.seconds)
    w, phase = processed_wrench(ep), ep.extras["phase"]
    lines = [spec.name]
    for ch, name in ((0, "fx"), (2, "fz"), (4, "my")):
        x = w[:, ch] - w[:, ch].mean()
        lf = signal.sosfiltfilt(signal.butter(4, 1.0, fs=ep.sampling_rate_hz, output="sos"), x)
        hf, total = x - lf, x.var()
        rows = {}
        for p in ("plunge", "traverse"):
            m = phase == PHASES.index(p)
            rows[p] = (m.mean(), lf[m].mean(), lf[m].std(), hf[m].std()) if m.any() else (0.0,) * 4
        tr, pl = rows["traverse"], rows["plunge"]
        lines.append(f"{name}: LF {lf.var() / total:.2f} HF {hf.var() / total:.2f} | traverse mean {tr[1]:+.0f} "
                     f"LF std {tr[2]:.1f} HF std {tr[3]:.1f} | plunge mean {pl[1]:+.0f} LF std {pl[2]:.1f} | "
                     f"traverse drift {tr[0] * tr[2] ** 2 / lf.var():.2f} of LF")
    return "\n  ".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="dataset base seed [0]")
    parser.add_argument("--episodes", nargs="+", default=["soft-1", "stiff-1"], help="episode names")
    parser.add_argument("--params", type=json.loads, default={}, help="pinned fields, JSON")
    parser.add_argument("--scale", type=json.loads, default={}, help="scaled fields, JSON")
    parser.add_argument("--config", type=json.loads, default={}, help="SimConfig fields, JSON")
    args = parser.parse_args()
    candidate.install(args.params, args.scale, args.config)
    specs = [s for s in default_specs(seed=args.seed) if s.name in args.episodes]
    if not specs:
        raise SystemExit(f"issue7_lf_budget: no episode named {args.episodes} in the dataset of seed {args.seed}")
    with ProcessPoolExecutor(2) as ex:
        for text in ex.map(budget, specs):
            print(text)


if __name__ == "__main__":
    main()
