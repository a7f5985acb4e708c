"""Where does a checkpoint's HF amplitude come from, and does it follow the label's envelope? (issue 10)

wRMSE scores the windowed RMS amplitude (W = 10 samples) of the > 1 Hz band: for a Gaussian model the predicted
amplitude is sqrt(mu_hf² + σ²) (digest §5.4), for a point model |mu_hf|. For one test episode at t_delay = 100 ms
this prints, per force channel: the label's mean HF amplitude, the model's (and how much of it its mean and its σ
carry), the correlation of the model's amplitude with the label's over time, and the wRMSE.

Usage: ``python docs/dev/hf_amplitude_fdn.py [CKPT] [DATA_DIR] [EPISODE]`` (defaults: ``default``,
``outputs/demo/data``, ``soft-1``; about 1-2 min on one core).
"""
from __future__ import annotations

import sys

import numpy as np
import torch

import estimator
from estimator.data import prepare_dataset
from estimator.episodes import load_dataset
from estimator.evaluate import reconstruct
from estimator.metrics import windowed_rms
from estimator.signal import decompose

W = 10
DELAY = 10


def main(ckpt: str = "default", data_dir: str = "outputs/demo/data", name: str = "soft-1") -> None:
    torch.set_num_threads(1)
    forecaster = estimator.load(ckpt)
    (ep,) = prepare_dataset(load_dataset(data_dir), names=[name])
    (rec,) = reconstruct(forecaster, [ep], [DELAY], batch_size=256)
    k = rec.index_of(DELAY)
    label, mean = rec.label[k].astype(np.float64), rec.mean[k].astype(np.float64)
    std = None if rec.std is None else rec.std[k].astype(np.float64)
    y_hf = decompose(label)[1]
    mu_hf = decompose(mean)[1]
    a_true = windowed_rms(y_hf, W)
    a_mu = windowed_rms(mu_hf, W)
    a_sd = windowed_rms(std, W) if std is not None else np.zeros_like(a_mu)
    a_pred = np.sqrt(a_mu**2 + a_sd**2)
    print(f"{ckpt} on {name} ({len(label)} samples), t_delay {DELAY * 10} ms")
    print("| channel | label amp | model amp | from mean | from σ | corr(model, label) | corr(mean part, label) "
          "| wRMSE |")
    print("|---|---|---|---|---|---|---|---|")
    for c, ch in enumerate(("fx", "fy", "fz")):
        r = np.corrcoef(a_pred[:, c], a_true[:, c])[0, 1]
        rm = np.corrcoef(a_mu[:, c], a_true[:, c])[0, 1]
        w = np.sqrt(np.mean((a_pred[:, c] - a_true[:, c]) ** 2))
        print(f"| {ch} | {a_true[:, c].mean():.2f} | {a_pred[:, c].mean():.2f} | {a_mu[:, c].mean():.2f} | "
              f"{a_sd[:, c].mean():.2f} | {r:.3f} | {rm:.3f} | {w:.2f} |")


if __name__ == "__main__":
    main(*sys.argv[1:])
