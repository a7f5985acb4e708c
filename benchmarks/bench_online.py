"""Benchmark: batched streaming update of the FDN online estimator (prints figures; not a test).

    python benchmarks/bench_online.py [--streams 16] [--threads 1] [--ticks 300]

Model: the paper-faithful FDN (configs/estimator/fdn.yaml, 1.95 M parameters, random weights — timing does not
depend on them). Per control tick every stream gets one sample (q, u); the estimator updates the causal features
and forecasts. Configurations:

- k = 1: a new forecast for every stream at every tick (B = streams forward pass per tick);
- k = 10, staggered: each stream refreshes every 10 ticks, spread so ~streams/10 forecasts run per tick
  (the estimate indexes the last forecast at horizon t_delay/dt - 1 + age, still delay-compensated).

Target (issue 4): <= 6 ms per batched update for 16 streams.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from estimator.data import NormStats
from estimator.forecaster import Forecaster
from estimator.models.fdn import FDN
from estimator.models.fdn_config import FDNConfig
from estimator.online import StreamingEstimator
from estimator.testing import synthetic_episode


def _time_updates(est: StreamingEstimator, q: np.ndarray, u: np.ndarray, warmup: int, ticks: int) -> np.ndarray:
    for i in range(warmup):
        est.update(q[i], u[i])
    times = np.empty(ticks)
    for k in range(ticks):
        i = warmup + k
        t0 = time.perf_counter()
        est.update(q[i], u[i])
        times[k] = time.perf_counter() - t0
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--streams", type=int, default=16)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--ticks", type=int, default=300, help="timed ticks after the warm-up (L + 20 ticks)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = FDNConfig.from_yaml("estimator/fdn.yaml")
    model = FDN(cfg, seed=0).eval()
    s, n = args.streams, cfg.n_joints
    episodes = [synthetic_episode(cfg.seq_len + 20 + args.ticks, seed=k) for k in range(s)]
    q = np.stack([e.q for e in episodes], axis=1)  # (ticks, S, n)
    u = np.stack([e.u for e in episodes], axis=1)
    # plausible scales: dq/qdot/qddot ~0.05, u ~1e6 Pa, q0 ~0.3 rad; wrench ~100 N
    std_i = np.r_[np.full(3 * n, 0.05), np.full(n, 1e6), np.full(n, 0.3)]
    stats = NormStats(np.zeros(5 * n), std_i, np.zeros(6), np.full(6, 100.0))
    forecaster = Forecaster(model, cfg, stats)
    print(f"FDN {sum(p.numel() for p in model.parameters()):,} parameters, torch threads {args.threads}, "
          f"{s} streams, {args.ticks} timed ticks")
    warm = cfg.seq_len + 20
    for label, kwargs in [
        ("k=1 (forecast every tick)", dict(refresh_period=1)),
        ("k=10, staggered", dict(refresh_period=10, stagger=True)),
        ("k=10, not staggered", dict(refresh_period=10)),
    ]:
        est = StreamingEstimator(forecaster, n_streams=s, t_delay_s=0.1, **kwargs)
        times = _time_updates(est, q, u, warm, args.ticks) * 1e3
        print(f"{label:<28} mean {times.mean():6.2f} ms  median {np.median(times):6.2f} ms  "
              f"p95 {np.percentile(times, 95):6.2f} ms  max {times.max():6.2f} ms   (target <= 6 ms)")
    feats = StreamingEstimator(forecaster, n_streams=s).features
    t0 = time.perf_counter()
    for i in range(200):
        feats.update(q[i], u[i])
    print(f"{'features only (causal filter)':<28} mean {(time.perf_counter() - t0) / 200 * 1e3:6.3f} ms per tick")


if __name__ == "__main__":
    main()
