"""Score a candidate physics change on issue 7's figures without editing the simulator (session-8 notes).

    PYTHONPATH=. MUJOCO_GL=egl python docs/dev/issue7_candidate.py [--seed 0] [--convergence]
        [--params JSON] [--scale JSON] [--config JSON]

``--params`` pins sampled session parameters by dataclass field (``{"material": {"process_damping": 1e5}}``;
sections ``material``, ``tool``, ``plan``, ``actuators`` (applied to J2–J4 alike)), ``--scale`` multiplies sampled
values (``{"plan": {"plunge_rate": 0.25}, "actuators": {"deadband": 0.1}}``), ``--config`` is merged into every
episode's ``SimConfig`` (``{"geometry": {"mount_hz": 6, "mount_rot_hz": 4, "mount_zeta": 0.3}}``). The change is
applied by wrapping :func:`fdn_env.sessions.sample_session` in this process and its workers (fork), so the
candidate runs on main's code as it is.

Prints, for the default 12-episode dataset of ``--seed`` (``fdn simulate --seed K``): the HF (> 1 Hz) share of the
processed sensor wrench pooled and per channel (fx fy fz mx my mz), of the noise-free true wrench, the raw energy
≤ 15 Hz, the per-episode max |f| / |m| and d_x / d_z ranges, the leave-one-out R² of [Δp, q] → 1 Hz wrench, and the
drum speed the operator's own episodes reach (max, and the largest episode's 99th percentile, of
|Δ tool_position| / 10 ms), and the share of the traverse phase the drum spends in contact (a rattling drum that
bounces out of the cut lifts the HF share for the wrong reason; main keeps it at ~100 %). With
``--convergence`` also the step-size figures of ``benchmarks/bench_step_convergence.py`` (its `figures`, 60 s
slot episodes, seeds 1–2, h = 1 and 0.25 ms). About 1.5 min on 2 processes (+ 0.5 min for the convergence check).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import fdn_env.dataset as dataset  # noqa: E402
import fdn_env.sim as sim  # noqa: E402
from fdn_env.dataset_stats import _znorm, processed_wrench  # noqa: E402
from fdn_env.fidelity import episode_figures, leave_one_out_r2, pooled_share  # noqa: E402
from fdn_env.generate import default_specs  # noqa: E402

_SECTIONS = ("material", "tool", "plan")


def _change(obj, pins: dict, scales: dict):
    fields = dict(pins)
    fields.update({k: getattr(obj, k) * v for k, v in scales.items()})
    return replace(obj, **fields) if fields else obj


def install(params: dict, scale: dict, config: dict) -> None:
    """Wrap the session sampler (and the episode runner's config) of this process with the candidate change."""
    unknown = sorted((set(params) | set(scale)) - set(_SECTIONS) - {"actuators"})
    if unknown:
        raise SystemExit(f"issue7_candidate: unknown sections {unknown}; accepted: {list(_SECTIONS) + ['actuators']}")
    original = sim.sample_session

    def sample(session, rng, overrides=None):
        sp = original(session, rng, overrides)
        for name in _SECTIONS:
            sp = replace(sp, **{name: _change(getattr(sp, name), params.get(name, {}), scale.get(name, {}))})
        acts = tuple(_change(a, params.get("actuators", {}), scale.get("actuators", {})) for a in sp.actuators)
        return replace(sp, actuators=acts)

    sim.sample_session = sample
    if config:
        run = dataset.simulate_episode
        base = dict(config)

        def simulate(*args, config=None, **kwargs):
            return run(*args, config={**base, **(config or {})}, **kwargs)

        dataset.simulate_episode = simulate


def _episode(spec):
    ep = dataset.simulate_episode(seed=spec.seed, session=spec.session, seconds=spec.seconds)
    ep.metadata["name"] = spec.name
    w = processed_wrench(ep)
    power = np.abs(np.fft.rfft(_znorm(w), axis=0)) ** 2
    freq = np.fft.rfftfreq(len(w), 1.0 / ep.sampling_rate_hz)
    speed = np.linalg.norm(np.diff(ep.extras["tool_position"], axis=0), axis=1) * ep.sampling_rate_hz
    return ep, episode_figures(ep), power[freq <= 1.0].sum(0), power[freq > 1.0].sum(0), speed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="dataset base seed [0]")
    parser.add_argument("--params", type=json.loads, default={}, help="pinned fields, JSON")
    parser.add_argument("--scale", type=json.loads, default={}, help="scaled fields, JSON")
    parser.add_argument("--config", type=json.loads, default={}, help="SimConfig fields, JSON")
    parser.add_argument("--convergence", action="store_true", help="also the step-size convergence figures")
    parser.add_argument("--episodes", action="store_true", help="also one line per episode")
    args = parser.parse_args()
    install(args.params, args.scale, args.config)
    with ProcessPoolExecutor(2) as ex:
        res = list(ex.map(_episode, default_specs(seed=args.seed)))
    figs = [r[1] for r in res]
    low, high = sum(r[2] for r in res), sum(r[3] for r in res)

    def span(key, scale=1.0, digits=0):
        v = [f[key] * scale for f in figs]
        return f"{min(v):.{digits}f}-{max(v):.{digits}f}"

    r2 = leave_one_out_r2([r[0] for r in res])
    speeds = np.concatenate([r[4] for r in res])
    print(f"seed {args.seed}: HF {high.sum() / (low + high).sum():.1%} (per channel "
          + " ".join(f"{x:.2f}" for x in high / (low + high))
          + f"), true {pooled_share(figs, '1hz_true'):.1%}; raw <= 15 Hz "
          f"{1 - pooled_share(figs, '15hz_raw'):.1%}")
    print(f"  max|f| {span('max_force_n')} N, max|m| {span('max_moment_nm')} Nm, d_x {span('d_x_m', 1e3)} mm, "
          f"d_z {span('d_z_m', 1e3, 1)} mm; LOO R² median {np.median(list(r2.values())):.2f}, min "
          f"{min(r2.values()):.2f} ({min(r2, key=r2.get)}); drum speed max {speeds.max():.2f} m/s, "
          f"largest episode p99 {max(np.percentile(r[4], 99) for r in res):.2f} m/s; drum in the cut "
          f"{min(f['traverse_contact_share'] for f in figs):.0%} of the traverse at least")
    if args.episodes:
        for r, f in zip(res, figs, strict=True):
            plan = r[0].metadata.get("plan", {})
            print(f"  {f['name']:8s} {f['session']:5s} {f['duration_s']:6.1f} s, max|f| {f['max_force_n']:5.0f} N, "
                  f"max|m| {f['max_moment_nm']:5.1f} Nm, d_x {1e3 * f['d_x_m']:5.1f} mm (plan "
                  f"{1e3 * plan.get('d_x', float('nan')):5.1f}), d_z {1e3 * f['d_z_m']:4.1f} mm, LOO R² "
                  f"{r2[f['name']]:.2f}, drum speed max {r[4].max():.2f} m/s, in the cut "
                  f"{f['traverse_contact_share']:.0%} of the traverse")
    if args.convergence:  # the benchmark's own figures, on the wrapped simulator (imported after install)
        spec = importlib.util.spec_from_file_location(
            "bench_step_convergence", Path(__file__).parents[2] / "benchmarks" / "bench_step_convergence.py")
        bench = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(bench)
        worst = 0.0
        for session in ("soft", "stiff"):
            for seed in (1, 2):
                ref, fine = (bench.figures(seed, session, 60.0, h) for h in (1e-3, 2.5e-4))
                ratios = {k: fine[k] / ref[k] for k in ref if ref[k]}
                worst = max(worst, *(abs(v - 1.0) for v in ratios.values()))
                print(f"  {session} seed {seed}, h = 0.25 / 1 ms: "
                      + " ".join(f"{k} x{v:.2f}" for k, v in ratios.items()))
        print(f"  largest deviation {100 * worst:.1f} % (target <= 10 %)")


if __name__ == "__main__":
    main()
