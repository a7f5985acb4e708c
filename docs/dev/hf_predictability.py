"""How predictable is the simulated 1-15 Hz wrench from the estimator's own inputs? (issue 10's 0.6x finding)

The paper's premise for FDN's HF head is that the vibration band is stochastic: a deterministic model can only
predict its mean (zero), so its windowed-RMS error (wRMSE) is large, while a probabilistic head matches the
amplitude through its variance. Where the HF band is instead driven by what the inputs see, a deterministic
sequence model can reproduce the amplitude and the 0.6x gap closes. This script measures that directly with
the simplest model there is: ridge regression on lagged inputs, fitted on the training episodes and scored on the
test episodes of the default split (the benchmark's), no neural network involved.

For each wrench channel it reports, on the test episodes pooled:
- ``HF share``: variance of the > 1 Hz residual / total variance of the centred label (the metrics' 1 Hz split);
- ``R2 wave now`` / ``R2 wave +100ms``: fraction of the HF residual's variance a linear causal filter of the HF
  inputs (q̇, q̈, u over the last 0.3 s) explains at t and at t + 100 ms (the benchmark's forecast offset);
- ``R2 amp +100ms``: the same for the windowed RMS amplitude (W = 10 samples, as wRMSE) at t + 100 ms, regressed
  on the lagged windowed RMS of the HF inputs — what wRMSE scores;
- ``wRMSE ridge`` against ``wRMSE zero``: wRMSE of that linear amplitude predictor and of predicting no HF at all,
  normalised by the label's HF std, and pooled over the force / torque channels in N / Nm as Table II pools them
  (the same windowed RMS and 1 Hz split; a Gaussian model with a zero HF mean and this σ would score exactly that).

Usage: ``python docs/dev/hf_predictability.py [DATA_DIR]`` (default ``outputs/demo/data``; ~1 min, one core).
"""
from __future__ import annotations

import sys

import numpy as np
from scipy.signal import butter, sosfilt

from estimator.data import default_split, prepare_dataset
from estimator.episodes import load_dataset
from estimator.metrics import windowed_rms
from estimator.signal import decompose

FS = 100.0
LAGS = np.arange(0, 31, 2)  # samples: 0 ... 0.3 s back
AHEAD = 10  # samples: the benchmark's 100 ms
W = 10  # windowed-RMS length of wRMSE (samples)
RIDGE = 1e-3  # relative to the mean diagonal of X^T X
_HP = butter(4, 1.0, btype="highpass", fs=FS, output="sos")
CHANNELS = ("fx", "fy", "fz", "mx", "my", "mz")


def _features(x: np.ndarray, n: int) -> np.ndarray:
    """HF part of [qdot, qddot, u] (N, 3n), causal: a 4th-order 1 Hz Butterworth high-pass run forward only, so a
    feature at t uses no sample after t (the label's split stays the metrics' zero-phase one)."""
    cols = x[:, n : 4 * n]
    return sosfilt(_HP, cols - cols[:1], axis=0)


def _lagged(f: np.ndarray, ahead: int) -> tuple[np.ndarray, slice]:
    """Rows t = max(LAGS) ... N - 1 - ahead of [f[t - l] for l in LAGS] plus a bias column; target slice t + ahead."""
    lmax = int(LAGS.max())
    n = f.shape[0] - lmax - ahead
    cols = [f[lmax - l : lmax - l + n] for l in LAGS]
    return np.concatenate(cols + [np.ones((n, 1))], axis=1), slice(lmax + ahead, lmax + ahead + n)


def _fit(xs: list[np.ndarray], ys: list[np.ndarray]) -> np.ndarray:
    xtx = sum(x.T @ x for x in xs)
    xty = sum(x.T @ y for x, y in zip(xs, ys, strict=True))
    lam = RIDGE * np.trace(xtx) / xtx.shape[0]
    return np.linalg.solve(xtx + lam * np.eye(xtx.shape[0]), xty)


def _ridge_r2(inputs: dict, targets: dict, train: list, test: list, ahead: int, floor: float | None = None):
    """Fit the lagged ridge map inputs -> targets ``ahead`` samples later on ``train``, predict ``test``.

    Returns ``(r2 per channel, predictions, truths)`` on the pooled test episodes; ``floor`` clips predictions
    from below (an amplitude is not negative)."""
    fit_x, fit_y = [], []
    for e in train:
        x, s = _lagged(inputs[e.name], ahead)
        fit_x.append(x)
        fit_y.append(targets[e.name][s])
    beta = _fit(fit_x, fit_y)
    pred, true = [], []
    for e in test:
        x, s = _lagged(inputs[e.name], ahead)
        y = x @ beta
        pred.append(y if floor is None else np.maximum(y, floor))
        true.append(targets[e.name][s])
    return _r2(pred, true), np.concatenate(pred), np.concatenate(true)


def _r2(pred: list[np.ndarray], true: list[np.ndarray]) -> np.ndarray:
    p = np.concatenate(pred)
    t = np.concatenate(true)
    return 1.0 - ((t - p) ** 2).sum(0) / ((t - t.mean(0)) ** 2).sum(0)


def main(data_dir: str = "outputs/demo/data") -> None:
    episodes = prepare_dataset(load_dataset(data_dir))
    split = default_split(episodes)
    n = episodes[0].n_joints
    train = [e for e in episodes if e.name in split.train]
    test = [e for e in episodes if e.name in split.test]
    feats = {e.name: _features(e.x, n) for e in episodes}
    scale = np.concatenate([feats[e.name] for e in train]).std(0) + 1e-12
    feats = {k: v / scale for k, v in feats.items()}
    hf = {e.name: decompose(e.wrench, fs_hz=FS)[1] for e in episodes}
    print(f"{data_dir}: train {list(split.train)}, test {list(split.test)}; causal-HF inputs [qdot, qddot, u] "
          f"x {len(LAGS)} lags (0-{LAGS.max() / FS:.2f} s), ridge {RIDGE}")

    rows: dict[str, np.ndarray] = {}
    centred = np.concatenate([e.wrench - e.wrench.mean(0) for e in test])
    hf_test = np.concatenate([hf[e.name] for e in test])
    rows["HF share"] = (hf_test**2).sum(0) / (centred**2).sum(0)
    for label, ahead in (("R2 wave now", 0), ("R2 wave +100ms", AHEAD)):
        rows[label] = _ridge_r2(feats, hf, train, test, ahead)[0]
    amp_in = {k: windowed_rms(v, W) for k, v in feats.items()}
    amp_out = {k: windowed_rms(v, W) for k, v in hf.items()}
    rows["R2 amp +100ms"], p, t = _ridge_r2(amp_in, amp_out, train, test, AHEAD, floor=0.0)
    std = hf_test.std(0)
    rows["wRMSE ridge (norm)"] = np.sqrt(((p - t) ** 2).mean(0)) / std
    rows["wRMSE zero (norm)"] = np.sqrt((t**2).mean(0)) / std
    pooled = {g: float(np.sqrt(((p[:, c] - t[:, c]) ** 2).mean())) for g, c in (("F", slice(0, 3)), ("T", slice(3, 6)))}

    print(f"| {'test episodes, pooled':22s} | " + " | ".join(f"{c:>6s}" for c in CHANNELS) + " |")
    print("|" + "---|" * (len(CHANNELS) + 1))
    for label, v in rows.items():
        print(f"| {label:22s} | " + " | ".join(f"{x:6.3f}" for x in v) + " |")
    print(f"linear amplitude predictor, wRMSE pooled as the benchmark's Table II (100 ms): "
          f"F {pooled['F']:.2f} N, T {pooled['T']:.2f} Nm")


if __name__ == "__main__":
    main(*sys.argv[1:])
