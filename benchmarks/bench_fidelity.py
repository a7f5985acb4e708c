"""Fidelity of the simulator against the paper's real data, over several default datasets (issue 7 acceptance).

    python benchmarks/bench_fidelity.py [--seeds 0 1 2 3] [--workers 2] [--config '{"drum_position": "current"}']

For each base seed, simulates the default 12-episode dataset (``fdn_env.generate.default_specs``: 6 soft + 6 stiff,
plan-driven durations, the episodes ``fdn simulate --seed K`` writes) and prints, per dataset and pooled over all of
them: HF (> 1 Hz) share of the processed wrench and of the noise-free true wrench (both low-passed at 15 Hz as in
``fdn_env.fidelity``), raw-sensor energy at <= 15 Hz, per-episode max |f| / max |m| ranges, d_z / d_x / |E[v_x]|
ranges, stiff > soft, the leave-one-out R² of the linear map [Δp, q] -> 1 Hz wrench in contact, and the share of
the traverse phase the drum spends in contact (a bouncing drum adds 1-15 Hz energy by losing the cut). Targets
(``fdn_env.fidelity.TARGETS`` and issue 7): HF 78-92 % (sensor and true), <= 15 Hz >= 90 %, max |f| 80-700 N and
max |m| 20-200 Nm for every episode, LOO R² median >= 0.7 and every episode >= 0.4, in contact >= 95 % of every
traverse. As a diagnostic (not an acceptance figure) it also prints the HF share and the raw <= 15 Hz share on the
paper's Fig. 5 protocol: non-overlapping 5,000-step windows, each z-normalised, which leaves out variation slower
than 50 s (the plunge's force hump, contact on/off) that DESIGN.md's whole-episode protocol counts as low-frequency
energy. ``--config`` (JSON) is merged into every episode's ``SimConfig`` (a candidate physics setting).
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from fdn_env.commands import sim_config_arg
from fdn_env.dataset import simulate_episode
from fdn_env.fidelity import PAPER_WINDOW, TARGETS, episode_figures, leave_one_out_r2, pooled_share
from fdn_env.generate import default_specs


def _one(job):
    spec, config = job
    ep = simulate_episode(seed=spec.seed, session=spec.session, seconds=spec.seconds, config=config)
    ep.metadata["name"] = spec.name
    return ep, episode_figures(ep)


def _report(label, figs, r2):
    hf = pooled_share(figs, "1hz")
    hf_true = pooled_share(figs, "1hz_true")
    b15 = 1.0 - pooled_share(figs, "15hz_raw")
    soft = [f for f in figs if f["session"] == "soft"]
    stiff = [f for f in figs if f["session"] == "stiff"]

    def rng(key, scale=1.0, items=figs):
        v = [abs(f[key]) * scale for f in items]
        return f"{min(v):.1f}-{max(v):.1f}"

    lo_hf, hi_hf = TARGETS["hf_share"]
    f_ok = all(TARGETS["max_force_n"][0] <= f["max_force_n"] <= TARGETS["max_force_n"][1] for f in figs)
    m_ok = all(TARGETS["max_moment_nm"][0] <= f["max_moment_nm"] <= TARGETS["max_moment_nm"][1] for f in figs)
    stiffer = np.mean([f["max_force_n"] for f in stiff]) > np.mean([f["max_force_n"] for f in soft])
    r2v = np.array(list(r2.values()))
    print(f"{label}: HF sensor {hf:.1%} true {hf_true:.1%} (target {lo_hf:.0%}-{hi_hf:.0%}); raw <= 15 Hz {b15:.1%} "
          f"(>= {TARGETS['below_15hz_share_min']:.0%})")
    hf_w = pooled_share(figs, "1hz_win")
    hf_true_w = pooled_share(figs, "1hz_true_win")
    b15_w = 1.0 - pooled_share(figs, "15hz_raw_win")
    print(f"  diagnostic, the paper's Fig. 5 protocol ({PAPER_WINDOW}-step windows, each z-normalised; not the "
          f"acceptance figures): HF sensor {hf_w:.1%} true {hf_true_w:.1%}; raw <= 15 Hz {b15_w:.1%}")
    print(f"  max|f| soft {rng('max_force_n', items=soft)} stiff {rng('max_force_n', items=stiff)} N "
          f"(all in band: {f_ok}); max|m| soft {rng('max_moment_nm', items=soft)} "
          f"stiff {rng('max_moment_nm', items=stiff)} Nm (all in band: {m_ok}); stiff > soft: {stiffer}")
    print(f"  d_z {rng('d_z_m', 1e3)} mm, d_x {rng('d_x_m', 1e3)} mm, |E[v_x]| {rng('mean_vx_m_s', 1e3)} mm/s, "
          f"durations {rng('duration_s')} s")
    print(f"  LOO R² median {np.median(r2v):.2f}, min {r2v.min():.2f} ({min(r2, key=r2.get)}) "
          "(targets >= 0.7 / >= 0.4)")
    in_cut = [f["traverse_contact_share"] for f in figs]
    print(f"  drum in contact {min(in_cut):.1%}-{max(in_cut):.1%} of the traverse "
          f"(every episode >= {TARGETS['traverse_contact_min']:.0%})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--config", type=sim_config_arg, default=None,
                        help='SimConfig fields merged into every episode, JSON, e.g. \'{"drum_position": "current"}\'')
    args = parser.parse_args()
    all_figs, all_r2 = [], {}
    t0 = time.perf_counter()
    for seed in args.seeds:
        specs = default_specs(seed=seed)
        with ProcessPoolExecutor(args.workers) as ex:
            results = list(ex.map(_one, [(spec, args.config) for spec in specs]))
        episodes = [r[0] for r in results]
        figs = [r[1] for r in results]
        r2 = leave_one_out_r2(episodes)
        _report(f"seed {seed}", figs, r2)
        all_figs += figs
        all_r2.update({f"s{seed}/{k}": v for k, v in r2.items()})
    _report(f"pooled over seeds {args.seeds}", all_figs, all_r2)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
