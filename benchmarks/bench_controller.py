"""Controller + Kalman-filter step time, observer accuracy, and closed-loop wall time per wrench source.

    python benchmarks/bench_controller.py [--checkpoint default|DIR] [--seconds 10] [--episodes 2] [--steps 5000]
                                          [--actuation-signal differential|load] [--parts step observer wall]

1. **Step time** (the issue's budget: ≤ 1 ms excluding the estimator): ``ImpedanceController.predict`` plus the
   ``FusedSource`` filter step (predict + update with both measurements, NIS) fed by precomputed inner estimates,
   so only the controller and the fusion are timed; the observer and FDN steps are timed separately.
2. **Observer accuracy**: the model observer run alongside the true sensor in closed loop (impedance controller on
   the sensor) on ForceGrinding-v0; rms error, bias and correlation of fx, fz, my against the true wrench in
   contact, per session. ``--actuation-signal load``: the env records the load pressure and the observer reads it
   (``pressure_model="load"``) — the figures its std for that signal comes from (``policies.observer.LOAD_STD``).
3. **Closed-loop wall time / simulated time** per row (sensor, delayed, observer, open loop, and fdn/fused when the
   FDN checkpoint loads), one 1-thread process.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import fdn_env  # noqa: E402, F401  (registers the envs)
import policies  # noqa: E402, F401  (registers the observer / fused sources)
from estimator.sources import WrenchEstimate, make_source  # noqa: E402
from policies.closed_loop import ClosedLoopConfig, _make_env, build_rows, run_episode  # noqa: E402
from policies.fusion import FusedSource  # noqa: E402
from policies.impedance import ImpedanceController  # noqa: E402
from policies.observer import ObserverSource  # noqa: E402


class _Replay:
    """A source replaying precomputed estimates (so the fusion step is timed without any estimator)."""

    def __init__(self, means: np.ndarray, std: float, privileged: bool = False):
        self.n_streams, self.horizons_s, self.privileged = 1, (0.1,), privileged
        self.means, self.std, self.k = means, np.full((1, 1, 6), std), 0

    def reset(self, stream_ids=None, **kwargs):
        self.k = 0

    def update(self, q, u, measurement=None):
        m = self.means[self.k % len(self.means)][None, None]
        self.k += 1
        return WrenchEstimate(m, self.std, np.ones(1, bool), np.ones(1, bool))


def bench_step(steps: int) -> None:
    rng = np.random.default_rng(0)
    truth = np.array([-80.0, 0.0, -150.0, 0.0, 20.0, 0.0])
    primary = _Replay(truth + rng.normal(0, 20, (1000, 6)), 20.0)
    observer = _Replay(truth + rng.normal(0, 80, (1000, 6)), 80.0)
    fused = FusedSource(primary, observer)
    ctrl = ImpedanceController(force_limit=300.0, max_normal_speed=0.008)
    obs = {"force_setpoint": np.array([150.0], np.float32)}
    q = np.zeros((1, 6))
    for _ in range(200):  # warm-up
        est = fused.update(q, q)
    t_f = t_c = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        est = fused.update(q, q)
        t1 = time.perf_counter()
        o = {**obs, "wrench_mean": est.mean[0].reshape(-1).astype(np.float32),
             "wrench_std": est.std[0].reshape(-1).astype(np.float32),
             "wrench_valid": np.array([float(est.valid[0])], np.float32)}
        ctrl.predict(o)
        t2 = time.perf_counter()
        t_f += t1 - t0
        t_c += t2 - t1
    total = 1e3 * (t_f + t_c) / steps
    print(f"[step] fusion (filterpy KF, 15 states, 9 measurements) {1e6 * t_f / steps:.0f} µs, impedance controller "
          f"{1e6 * t_c / steps:.0f} µs, together {total:.3f} ms per step (budget 1 ms: "
          f"{'met' if total <= 1.0 else 'NOT met'})")
    obs_src = ObserverSource(1, static_s=0.5)
    q6 = np.array([[0.0, -0.5, 1.4, -0.9, 0.0, 0.0]])
    u6 = np.array([[0.0, -1e6, -3e6, 0.0, 0.0, 0.0]])
    for _ in range(100):
        obs_src.update(q6, u6)
    t0 = time.perf_counter()
    for _ in range(1000):
        obs_src.update(q6, u6)
    print(f"[step] model observer (estimator, excluded from the budget): {(time.perf_counter() - t0):.3f} ms per step")


def bench_observer(episodes: int, seconds: float, signal: str = "differential") -> None:
    env_kwargs = {} if signal == "differential" else {"sim_config": {"actuation_signal": signal}}
    obs_cfg = {} if signal == "differential" else {"pressure_model": "load"}
    for session in ("soft", "stiff"):
        env = _make_env(ClosedLoopConfig(episode_seconds=seconds, env_kwargs=env_kwargs), session)
        ctrl = ImpedanceController.from_config(env=env)
        errs, truths = [], []
        for seed in range(episodes):
            sensor = make_source("sensor", static_s=env.unwrapped.static_seconds)
            obs_src = ObserverSource(1, config=obs_cfg, static_s=env.unwrapped.static_seconds)
            log = []

            class Both:
                n_streams, horizons_s = 1, (0.1,)

                def reset(self, ids=None, sensor=sensor, obs_src=obs_src, **kw):
                    sensor.reset(ids)
                    obs_src.reset(ids)

                def update(self, q, u, m=None, log=log, sensor=sensor, obs_src=obs_src):
                    a = sensor.update(q, u, m)
                    b = obs_src.update(q, u, m)
                    log.append((a.mean[0, 0], b.mean[0, 0], bool(b.valid[0] and a.valid[0])))
                    return a

            run_episode(env, ctrl, Both(), seed)
            a = np.array([r[0] for r in log])
            b = np.array([r[1] for r in log])
            v = np.array([r[2] for r in log])
            errs.append((b - a)[v][:, [0, 2, 4]])
            truths.append(a[v][:, [0, 2, 4]])
        e, t = np.concatenate(errs), np.concatenate(truths)
        corr = [np.corrcoef(t[:, k], t[:, k] + e[:, k])[0, 1] for k in range(3)]
        print(f"[observer, {signal}] {session}: rms error fx/fz/my {np.sqrt((e**2).mean(0)).round(1).tolist()} N|Nm, "
              f"bias {e.mean(0).round(1).tolist()}, truth rms {np.sqrt((t**2).mean(0)).round(1).tolist()}, correlation "
              f"{np.round(corr, 2).tolist()} ({episodes} episodes x {seconds:.0f} s)")
        env.close()


def bench_wall(checkpoint: str, seconds: float) -> None:
    rows = ["sensor", "delayed", "observer", "open_loop"]
    try:
        make_source("fdn", forecaster=checkpoint)
        rows[2:2] = ["fdn", "fused"]
    except (FileNotFoundError, OSError, ValueError) as exc:
        print(f"[wall] no FDN checkpoint {checkpoint!r} ({exc}); fdn/fused rows skipped")
    cfg = ClosedLoopConfig(rows=tuple(rows), sessions=("soft",), episodes=1, episode_seconds=seconds,
                           checkpoint=checkpoint)
    env = _make_env(cfg, "soft")
    for row in build_rows(cfg):
        m = run_episode(env, row.make_policy(env), row.make_source(env) if row.make_source else None, 0)["metrics"]
        print(f"[wall] {row.name:10s} {m['wall_s']:6.2f} s wall for {m['sim_s']:.1f} s simulated = "
              f"{m['wall_per_sim']:.3f} x real time (estimator {m['estimator_ms_per_step']:.2f} ms/step, policy "
              f"{m['policy_ms_per_step']:.3f} ms/step)")
    env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", default="default")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--actuation-signal", choices=("differential", "load"), default="differential",
                        help="what the env's pressure channels record (and the observer reads) in [observer]")
    parser.add_argument("--parts", nargs="+", choices=("step", "observer", "wall"),
                        default=["step", "observer", "wall"])
    args = parser.parse_args()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    if "step" in args.parts:
        bench_step(args.steps)
    if "observer" in args.parts:
        bench_observer(args.episodes, args.seconds, args.actuation_signal)
    if "wall" in args.parts:
        bench_wall(args.checkpoint, args.seconds)


if __name__ == "__main__":
    main()
