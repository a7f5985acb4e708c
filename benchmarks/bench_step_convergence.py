"""Does the simulator's cutting force converge with the physics step? (issue 7 acceptance figure)

    python benchmarks/bench_step_convergence.py [--seconds 60] [--seeds 1 2] [--dts 0.001 0.0005 0.00025]
        [--config '{"drum_path": "linear"}'] [--realisations 4 --workers 2]

Simulates the same seeded slot-start episodes (both sessions) at each physics step ``h`` and prints, per session and
seed, the mean |f| in contact, the 99th-percentile |f|, the HF (> 1 Hz) share of the true wrench and the removed
volume, with the ratio to the largest step. Target: every figure at the smallest step within 10 % of the largest.
``--config`` (JSON) is merged into every episode's ``SimConfig`` (its ``physics_dt`` is the benchmark's).

The contact is chaotic: a last-digit change of the step gives another realisation of the same physics, and a 60 s
statistic (a p99, an intermittent bounce) scatters between realisations. ``--realisations R`` runs each case R times
at ``h·(1 + r·2e-12)``, r = 0 … R−1, and prints each figure's ensemble mean, its ratio to the largest step's, and the
realisation spread (largest |x / mean − 1| among the R runs at that step): a step dependence shows as a ratio
beyond the spread. Realisation 0 is the plain run, so the single-run verdict is printed as well.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from fdn_env.commands import sim_config_arg  # noqa: E402
from fdn_env.dataset import simulate_episode  # noqa: E402


def hf_share(wrench: np.ndarray, fs_hz: float = 100.0) -> float:
    """Energy share above 1 Hz of the per-channel z-normalised wrench (N, 6), as ``DESIGN.md`` defines it."""
    x = (wrench - wrench.mean(0)) / np.maximum(wrench.std(0), 1e-12)
    power = np.abs(np.fft.rfft(x, axis=0)) ** 2
    freq = np.fft.rfftfreq(len(x), 1.0 / fs_hz)
    total = power.sum()
    return float(power[freq > 1.0].sum() / total) if total > 0.0 else float("nan")  # nan: no wrench at all


FIGURES = ("mean_f_contact_N", "p99_f_N", "hf_share", "removed_cm3")
#: relative step perturbation between realisations: far below any physical effect of the step, far above rounding
REALISATION_EPS = 2e-12


def figures(seed: int, session: str, seconds: float, dt: float, config: dict | None = None) -> dict[str, float]:
    """The four convergence figures of one episode at physics step ``dt`` [s] (``config``: more SimConfig fields)."""
    ep = simulate_episode(seed, session, seconds=seconds, config={**(config or {}), "physics_dt": dt})
    w = ep.extras["wrench_true_base"]
    contact = ep.extras["contact"]
    f = np.linalg.norm(w[:, :3], axis=1)
    return {
        "mean_f_contact_N": float(f[contact].mean()) if contact.any() else 0.0,
        "p99_f_N": float(np.percentile(f, 99)),
        "hf_share": hf_share(w),
        "removed_cm3": float(ep.extras["removed_volume"][-1] * 1e6),
    }


def _timed_figures(args: tuple) -> dict[str, float]:
    t0 = time.perf_counter()
    out = figures(*args)
    out["wall_s"] = time.perf_counter() - t0
    return out


def _ratios(r: dict, ref: dict) -> dict[str, float]:
    return {k: r[k] / ref[k] if ref[k] else float("nan") for k in FIGURES}


def _deviation(ratios: dict[str, float]) -> float:
    return max((abs(v - 1.0) for v in ratios.values() if np.isfinite(v)), default=0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="episode length, s (default 60)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2], help="seeds (default 1 2)")
    parser.add_argument("--dts", type=float, nargs="+", default=[1e-3, 5e-4, 2.5e-4], help="physics steps, s")
    parser.add_argument("--config", type=sim_config_arg, default={},
                        help='SimConfig fields merged into every episode, JSON, e.g. \'{"drum_path": "linear"}\'')
    parser.add_argument("--realisations", type=int, default=1,
                        help="runs per case, each at h·(1 + r·2e-12) (1–8, default 1: the plain run)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    args = parser.parse_args()
    if "physics_dt" in args.config:
        parser.error(f"--config must not set physics_dt (the benchmark's --dts do), got {args.config!r}")
    if not 1 <= args.realisations <= 8:
        parser.error(f"--realisations must be 1–8 (the perturbed step must still divide the 10 ms tick), "
                     f"got {args.realisations}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    n_r = args.realisations
    cases = [(session, seed) for session in ("soft", "stiff") for seed in args.seeds]
    jobs = [(seed, session, args.seconds, dt * (1.0 + r * REALISATION_EPS), args.config)
            for session, seed in cases for dt in args.dts for r in range(n_r)]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(_timed_figures, jobs))
    else:
        results = [_timed_figures(job) for job in jobs]
    worst = worst_single = worst_spread = 0.0
    it = iter(results)
    for session, seed in cases:
        runs = {dt: [next(it) for _ in range(n_r)] for dt in args.dts}
        mean = {dt: {k: float(np.mean([r[k] for r in rs])) for k in FIGURES} for dt, rs in runs.items()}
        ref, ref0 = mean[args.dts[0]], runs[args.dts[0]][0]
        for dt, m in mean.items():
            ratios = _ratios(m, ref)
            worst = max(worst, _deviation(ratios))
            worst_single = max(worst_single, _deviation(_ratios(runs[dt][0], ref0)))
            line = (f"{session:5s} seed {seed} h = {dt * 1e3:.3f} ms: mean|f| {m['mean_f_contact_N']:7.1f} N "
                    f"p99 {m['p99_f_N']:7.1f} N HF {m['hf_share']:.3f} removed {m['removed_cm3']:7.2f} cm³ | "
                    + " ".join(f"{k.split('_')[0]}x{v:.3f}" for k, v in ratios.items()))
            if n_r > 1:
                spread = {k: max(abs(r[k] / m[k] - 1.0) if m[k] else 0.0 for r in runs[dt]) for k in FIGURES}
                worst_spread = max(worst_spread, *spread.values())
                line += " | spread " + " ".join(f"{k.split('_')[0]} {v:.3f}" for k, v in spread.items())
            line += f" ({sum(r['wall_s'] for r in runs[dt]):.0f} s)"
            print(line, flush=True)
    label = f"h = {args.dts[0] * 1e3:g} ms"
    if n_r == 1:
        print(f"largest relative deviation from {label}: {100 * worst:.1f} % (target <= 10 %)")
    else:
        print(f"largest relative deviation from {label}, plain runs (realisation 0): {100 * worst_single:.1f} % "
              f"(target <= 10 %)")
        print(f"largest relative deviation of the {n_r}-realisation means from {label}: {100 * worst:.1f} %")
        print(f"largest realisation spread (same step, {n_r} realisations): {100 * worst_spread:.1f} %")


if __name__ == "__main__":
    main()
