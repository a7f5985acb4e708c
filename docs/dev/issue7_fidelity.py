"""Issue-7 calibration: fidelity figures (fdn_env.fidelity definitions) of 60 s episodes, sensor and true wrench.

python docs/dev/issue7_fidelity.py '[{}]' 60 1,2 stiff,soft
"""
import sys, json, numpy as np
from concurrent.futures import ProcessPoolExecutor


def run(args):
    sess, seed, params, secs = args
    p = dict(params); cfg = p.pop("cfg", {})
    from fdn_env.dataset import simulate_episode
    from fdn_env.fidelity import episode_figures
    from fdn_env.dataset_stats import band_energy
    from estimator.signal import lowpass
    ep = simulate_episode(seed, sess, seconds=secs, config=cfg or None, params=p)
    fig = episode_figures(ep)
    w = ep.extras["wrench_true_base"]; fs = ep.sampling_rate_hz
    lo, hi = band_energy([lowpass(w, fs, 15.0)], fs, 1.0)
    lo15, hi15 = band_energy([w], fs, 15.0)
    tp = ep.extras["tool_position"]; v = np.linalg.norm(np.diff(tp, axis=0) / 0.01, axis=1)
    hf = fig["energy_gt_1hz"] / (fig["energy_gt_1hz"] + fig["energy_le_1hz"])
    b15 = fig["energy_le_15hz_raw"] / (fig["energy_le_15hz_raw"] + fig["energy_gt_15hz_raw"])
    return (f"{sess:5s} s{seed} {json.dumps(params)}: div {int(ep.metadata['diverged'])} vmax {v.max()*1e3:4.0f}mm/s "
            f"HF {hf:.2f} HFtrue {hi/(lo+hi):.2f} <=15raw {b15:.2f} <=15true {lo15/(lo15+hi15):.2f} "
            f"maxf {fig['max_force_n']:4.0f} maxm {fig['max_moment_nm']:4.0f} dz {fig['d_z_m']*1e3:5.1f} dx {fig['d_x_m']*1e3:4.0f} vx {fig['mean_vx_m_s']*1e3:.2f}")


if __name__ == "__main__":
    grid = json.loads(sys.argv[1]); secs = float(sys.argv[2]) if len(sys.argv) > 2 else 60
    seeds = [int(s) for s in sys.argv[3].split(",")] if len(sys.argv) > 3 else [1, 2]
    sessions = sys.argv[4].split(",") if len(sys.argv) > 4 else ["soft", "stiff"]
    jobs = [(s, seed, p, secs) for p in grid for s in sessions for seed in seeds]
    with ProcessPoolExecutor(2) as ex:
        for r in ex.map(run, jobs):
            print(r, flush=True)
