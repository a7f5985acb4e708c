import sys, json, numpy as np
from concurrent.futures import ProcessPoolExecutor
from fdn_env.dataset import simulate_episode
def hf(x):
    x = (x - x.mean(0)) / (x.std(0) + 1e-9); F = np.abs(np.fft.rfft(x, axis=0))**2; fr = np.fft.rfftfreq(len(x), 0.01)
    return F[fr > 1].sum() / F.sum(), F[fr <= 15].sum() / F.sum()
def run(args):
    sess, seed, params, secs = args
    p = dict(params); h = p.pop("h", 1e-3)
    ep = simulate_episode(seed, sess, seconds=secs, config={"physics_dt": h}, params=p)
    w = ep.extras["wrench_true_base"]; tp = ep.extras["tool_position"]; c = ep.extras["contact"]
    R = ep.sensor_rotation; raw = ep.wrench_raw
    base = np.concatenate([np.einsum('nij,nj->ni', R, raw[:, :3]), np.einsum('nij,nj->ni', R, raw[:, 3:])], 1)
    f = np.linalg.norm(w[:, :3], axis=1); v = np.linalg.norm(np.diff(tp, axis=0) / 0.01, axis=1)
    return (f"{sess} s{seed} {params}: vmax {v.max()*1e3:.0f} mm/s  mean|f|c {f[c].mean():.0f} p99 {np.percentile(f,99):.0f} max {f.max():.0f}"
            f" |m|max {np.abs(w[:,3:]).max():.0f} HFtrue {hf(w)[0]:.2f} HFraw {hf(base)[0]:.2f} raw<=15 {hf(base)[1]:.2f} cfrac {c.mean():.2f}")
if __name__ == "__main__":
    grid = json.loads(sys.argv[1]); secs = float(sys.argv[2]) if len(sys.argv) > 2 else 60
    jobs = [(s, seed, p, secs) for p in grid for s in ("soft", "stiff") for seed in (1, 2)]
    with ProcessPoolExecutor(2) as ex:
        for r in ex.map(run, jobs): print(r, flush=True)
