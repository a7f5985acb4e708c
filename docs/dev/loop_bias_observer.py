"""Offline: observer normal-force bias vs depth on a force record."""
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np

from estimator.episodes import load_episode
from policies.observer import ObserverSource

for f in sys.argv[1:]:
    ep = load_episode(f); ex = ep.extras; n = len(ep.q)
    st = float(ep.metadata.get("static_window_s", [0, 3])[1])
    src = ObserverSource(n_streams=1, horizons_s=(0.1,), static_s=st); src.reset()
    est = np.full(n, np.nan)
    for k in range(n):
        e = src.update(ep.q[k:k+1], ep.u[k:k+1])
        if bool(np.asarray(e.valid)[0]): est[k] = -float(np.asarray(e.mean)[0, 0, 2])
    true = -np.asarray(ex["wrench_true_base"])[:, 2]
    err = est - true; c = np.asarray(ex["contact"]) & np.isfinite(err); d = np.asarray(ex["depth"]) * 1e3
    print(os.path.basename(f), f"observer bias {err[c].mean():+.1f}")
    for lo in range(0, 50, 5):
        m = c & (d >= lo) & (d < lo + 5)
        if m.sum() > 100: print(f"   depth {lo:2d}-{lo+5:2d} mm: n {m.sum():5d} bias {err[m].mean():+6.1f} true {true[m].mean():6.1f}")
