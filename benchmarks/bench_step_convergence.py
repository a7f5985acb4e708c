"""Does the simulator's cutting force converge with the physics step? (issue 7 acceptance figure)

    python benchmarks/bench_step_convergence.py [--seconds 60] [--seeds 1 2] [--dts 0.001 0.0005 0.00025]
        [--config '{"drum_path": "linear"}']

Simulates the same seeded slot-start episodes (both sessions) at each physics step ``h`` and prints, per session and
seed, the mean |f| in contact, the 99th-percentile |f|, the HF (> 1 Hz) share of the true wrench and the removed
volume, with the ratio to the largest step. Target: every figure at the smallest step within 10 % of the largest.
``--config`` (JSON) is merged into every episode's ``SimConfig`` (its ``physics_dt`` is the benchmark's).
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from fdn_env.dataset import simulate_episode  # noqa: E402


def hf_share(wrench: np.ndarray, fs_hz: float = 100.0) -> float:
    """Energy share above 1 Hz of the per-channel z-normalised wrench (N, 6), as ``DESIGN.md`` defines it."""
    x = (wrench - wrench.mean(0)) / np.maximum(wrench.std(0), 1e-12)
    power = np.abs(np.fft.rfft(x, axis=0)) ** 2
    freq = np.fft.rfftfreq(len(x), 1.0 / fs_hz)
    return float(power[freq > 1.0].sum() / power.sum())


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="episode length, s (default 60)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2], help="seeds (default 1 2)")
    parser.add_argument("--dts", type=float, nargs="+", default=[1e-3, 5e-4, 2.5e-4], help="physics steps, s")
    parser.add_argument("--config", type=json.loads, default={},
                        help='SimConfig fields merged into every episode, JSON, e.g. \'{"drum_path": "linear"}\'')
    args = parser.parse_args()
    if not isinstance(args.config, dict) or "physics_dt" in args.config:
        parser.error(f"--config must be a JSON object without physics_dt, got {args.config!r}")
    worst = 0.0
    for session in ("soft", "stiff"):
        for seed in args.seeds:
            rows = {}
            for dt in args.dts:
                t0 = time.perf_counter()
                rows[dt] = figures(seed, session, args.seconds, dt, args.config)
                rows[dt]["wall_s"] = time.perf_counter() - t0
            ref = rows[args.dts[0]]
            for dt, r in rows.items():
                ratios = {k: r[k] / ref[k] if ref[k] else float("nan") for k in ("mean_f_contact_N", "p99_f_N",
                                                                                  "hf_share", "removed_cm3")}
                worst = max(worst, *(abs(v - 1.0) for v in ratios.values() if np.isfinite(v)))
                print(f"{session:5s} seed {seed} h = {dt * 1e3:.3f} ms: mean|f| {r['mean_f_contact_N']:7.1f} N "
                      f"p99 {r['p99_f_N']:7.1f} N HF {r['hf_share']:.3f} removed {r['removed_cm3']:7.2f} cm³ | "
                      + " ".join(f"{k.split('_')[0]}x{v:.3f}" for k, v in ratios.items())
                      + f" ({r['wall_s']:.0f} s)", flush=True)
    print(f"largest relative deviation from h = {args.dts[0] * 1e3:g} ms: {100 * worst:.1f} % (target <= 10 %)")


if __name__ == "__main__":
    main()
