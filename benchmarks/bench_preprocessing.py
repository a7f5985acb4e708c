"""Benchmark: episode preprocessing and pooled metrics (issue 2, "Performance").

Prints the wall time of
  1. ``prepare_episode`` on one synthetic 600 s episode (60,000 samples x 6 joints),
  2. delay-compensated reconstruction + ``evaluate_reconstructions`` over four test episodes with the lengths of the
     authors' test split (289, 149, 418, 593 s; probabilistic forecasts, physical and normalised scale),
  3. one streaming ``CausalInputFilter.update`` for 16 streams (the online per-tick cost).

Usage: ``python benchmarks/bench_preprocessing.py [--repeats 5]``. Figures are medians over the repeats.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from estimator.metrics import evaluate_reconstructions, forecast_episode
from estimator.signal import CausalInputFilter, prepare_episode
from estimator.testing import synthetic_episode


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    episode = synthetic_episode(60_000, seed=0)
    prepare_episode(episode)  # warm caches (filter design, FFT plans)
    t_prep = _median_time(lambda: prepare_episode(episode), args.repeats)
    print(f"prepare_episode, 600 s episode (60000 x 6 joints): {t_prep * 1e3:8.1f} ms")

    rng = np.random.default_rng(0)
    hist_len, horizon, t_d = 100, 100, 10
    episodes = []
    for i, seconds in enumerate((289, 149, 418, 593)):
        _, label = prepare_episode(synthetic_episode(seconds * 100, seed=10 + i))
        noisy = label + rng.normal(0, 5.0, label.shape)
        # forecasts of window j = noisy label over its horizon (a strided view: no 60k x 100 x 6 copy)
        windows = np.lib.stride_tricks.sliding_window_view(noisy, horizon, axis=0)[hist_len:]  # (N-L-T+1, 6, T)
        mean = np.moveaxis(windows, -1, 1)
        std = np.broadcast_to(5.0, mean.shape)
        episodes.append((label, mean, std))
    norm = {"mean_o": np.zeros(6), "std_o": np.full(6, 50.0)}

    def run_metrics() -> None:
        preds = [
            forecast_episode(label, mean, std, t_delay_steps=t_d, first_index=hist_len - 1)
            for label, mean, std in episodes
        ]
        evaluate_reconstructions(preds, norm=norm)

    run_metrics()
    t_metrics = _median_time(run_metrics, args.repeats)
    n_total = sum(len(e[0]) for e in episodes)
    print(f"reconstruction + metrics, 4 test episodes ({n_total} samples): {t_metrics * 1e3:8.1f} ms")

    filt = CausalInputFilter(16, 6)
    q = rng.normal(size=(16, 6))
    u = rng.normal(size=(16, 6))
    filt.update(q, u)
    n_updates = 2000
    start = time.perf_counter()
    for _ in range(n_updates):
        filt.update(q, u)
    per_update = (time.perf_counter() - start) / n_updates
    print(f"CausalInputFilter.update, 16 streams, 1 sample: {per_update * 1e6:8.1f} us")


if __name__ == "__main__":
    main()
