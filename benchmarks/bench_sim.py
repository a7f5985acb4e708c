"""Physics-only speed of the grinding simulator: µs per physics step and ms per 100 Hz tick (one core).

Runs a scripted-operator episode segment in contact (slot start) and in free air, and extrapolates the wall
time of the default 12-episode dataset (~66 min of robot time) on 2 worker processes. With ``--cold-start`` it
also times, in fresh processes, the first ``GrindingSimulator().reset()`` with an empty numba cache (the one-off
kernel compilation) and with the cache filled (every later process).

    python benchmarks/bench_sim.py [--seconds 60] [--cold-start]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from fdn_env.operator import ScriptedOperator
from fdn_env.sim import GrindingSimulator


def run(seconds: float, session: str, start: str) -> float:
    """Seconds of wall time per control tick for ``seconds`` of simulated time."""
    sim = GrindingSimulator()
    s = sim.reset(0, session, {"start": start, "seconds": seconds})
    sp = sim.session_params
    op = ScriptedOperator(sp, np.random.default_rng(0), sim.surface_height, sp.tool.radius)
    n = int(seconds / sim.dt)
    t0 = time.perf_counter()
    for _ in range(n):
        v, pr = op.command(s)
        s = sim.step(sim.tool_velocity_to_valve(v, pr))
    return (time.perf_counter() - t0) / n


_FIRST_RESET = (
    "import time; t0 = time.perf_counter(); from fdn_env.sim import GrindingSimulator; "
    "GrindingSimulator().reset(0, 'soft'); print(time.perf_counter() - t0)"
)


def cold_start() -> tuple[float, float]:
    """Seconds to import + build + first reset in a fresh process: (empty numba cache, filled cache)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = [float(subprocess.run([sys.executable, "-c", _FIRST_RESET], env=env, check=True, capture_output=True,
                                    text=True).stdout.strip()) for _ in range(2)]
    return out[0], out[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per case")
    parser.add_argument("--cold-start", action="store_true", help="also time the first reset in fresh processes")
    args = parser.parse_args()
    if args.cold_start:
        cold, warm = cold_start()
        print(f"first GrindingSimulator().reset() in a fresh process: {cold:.1f} s with an empty numba cache "
              f"(compiles the kernels once), {warm:.2f} s with the cache filled")
    sim = GrindingSimulator()
    print(f"physics dt {sim.config.physics_dt * 1e3:.1f} ms, {sim.n_sub} physics steps per 10 ms tick")
    worst = 0.0
    for session, start, label in (("soft", "slot", "soft, cutting"), ("stiff", "slot", "stiff, cutting"),
                                  ("soft", "above", "soft, approach (free air)")):
        per_tick = run(args.seconds, session, start)
        worst = max(worst, per_tick)
        print(f"{label:28s}: {per_tick * 1e3:6.3f} ms/tick  {per_tick / sim.n_sub * 1e6:6.1f} us/physics step  "
              f"{sim.dt / per_tick:7.1f}x real time  ({1.0 / per_tick:,.0f} ticks/s)")
    robot_s = 66 * 60
    print(f"default dataset ({robot_s} s of robot time) at the slowest rate on 2 workers: "
          f"{robot_s / sim.dt * worst / 2 / 60:.1f} min (target <= 10 min)")


if __name__ == "__main__":
    main()
