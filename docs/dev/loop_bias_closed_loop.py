"""Decompose closed-loop normal-force error per source (diagnostic, tuning seeds 100+)."""
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np
from scipy.signal import butter, sosfiltfilt

from policies.closed_loop import ClosedLoopConfig, _impedance, _make_env, _source_factory, run_episode

rows = sys.argv[1].split(",")
seeds = [int(s) for s in sys.argv[2].split(",")]
extra = eval(sys.argv[3]) if len(sys.argv) > 3 else {}
cfg = ClosedLoopConfig(rows=tuple(rows), **extra)
sos = butter(2, 1.0, fs=100.0, output="sos")
for row in rows:
    acc = []
    for session in ("soft", "stiff"):
        env = _make_env(cfg, session)
        src = _source_factory(row, cfg)(env)
        pol = _impedance(cfg)(env)
        for seed in seeds:
            r = run_episode(env, pol, src, seed)
            tr = r["traces"]; m = r["metrics"]
            t = tr["t"]; fn = tr["normal_force"]; sp = tr["setpoint"]; est = tr["estimate"]; c = tr["contact"]
            e = fn - sp
            elf = sosfiltfilt(sos, e); ehf = e - elf
            ok = c & np.isfinite(est)
            ee = est - fn
            lf_fn = sosfiltfilt(sos, fn); lf_est = sosfiltfilt(sos, np.nan_to_num(est))
            acc.append([m["rms_force_error_N"], e[c].mean(), elf[c].std(), np.sqrt((ehf[c]**2).mean()),
                        ee[ok].mean(), np.sqrt((ee[ok]**2).mean()), np.sqrt(((lf_est-lf_fn)[ok]**2).mean()),
                        np.nanmean(tr["estimate_std"][ok]), m["time_over_limit_s"], m["removed_volume_cm3"]])
        env.close()
    a = np.array(acc)
    print(f"{row:9s} RMS {a[:,0].mean():6.1f} | err bias {a[:,1].mean():+6.1f} LFstd {a[:,2].mean():5.1f} HF {a[:,3].mean():5.1f} | est-true bias {a[:,4].mean():+6.1f} rms {a[:,5].mean():5.1f} LF rms {a[:,6].mean():5.1f} | std {a[:,7].mean():5.1f} | over {a[:,8].mean():.3f} rem {a[:,9].mean():.1f}", flush=True)
