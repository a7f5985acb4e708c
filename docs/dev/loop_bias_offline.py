"""Offline: stream episodes' (q, u) through the FDN source; normal-force estimate bias in contact (first/second half)."""
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl"); os.environ["OMP_NUM_THREADS"] = "1"
import numpy as np
import torch

torch.set_num_threads(1)
from estimator.episodes import load_episode
from estimator.sources import make_source

ckpt = sys.argv[1]; files = sys.argv[2:]
for f in files:
    ep = load_episode(f)
    ex = ep.extras
    n = len(ep.q)
    src = make_source("fdn", n_streams=1, horizons_s=(0.1,), static_s=float(ep.metadata.get("static_window_s", [0, 3])[1]), forecaster=ckpt)
    src.reset()
    est = np.full(n, np.nan)
    for k in range(n):
        e = src.update(ep.q[k:k+1], ep.u[k:k+1])
        if bool(np.asarray(e.valid)[0]):
            est[k] = -float(np.asarray(e.mean)[0, 0, 2])
    true = -np.asarray(ex["wrench_true_base"])[:, 2]
    h = 10
    err = est[:-h] - true[h:]
    c = np.asarray(ex["contact"])[h:] & np.isfinite(err)
    idx = np.flatnonzero(c)
    half = idx[: len(idx)//2], idx[len(idx)//2:]
    depth = np.asarray(ex["depth"])[h:]
    print(f"{os.path.basename(f):40s} bias {err[c].mean():+6.1f} N (1st {err[half[0]].mean():+6.1f}, 2nd {err[half[1]].mean():+6.1f}) "
          f"rms {np.sqrt(np.mean(err[c]**2)):5.1f}  true mean {true[h:][c].mean():6.1f}  depth {depth[c].mean()*1e3:5.1f} mm", flush=True)
    if os.environ.get("BINS"):
        d = depth[c] * 1e3; e = err[c]; tt = np.arange(len(err))[c] * 0.01
        vz = np.gradient(np.asarray(ex["tool_position"])[:, 2], 0.01)[h:][c] * 1e3
        for lo in range(0, 50, 5):
            m = (d >= lo) & (d < lo + 5)
            if m.sum() > 100: print(f"   depth {lo:2d}-{lo+5:2d} mm: n {m.sum():5d} bias {e[m].mean():+6.1f}  t {tt[m].mean():5.1f}s vz {vz[m].mean():+.2f} mm/s")
