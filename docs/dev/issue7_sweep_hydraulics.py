import sys, json, numpy as np
from dataclasses import replace
from concurrent.futures import ProcessPoolExecutor
def hf(x):
    x = (x - x.mean(0)) / (x.std(0) + 1e-9); F = np.abs(np.fft.rfft(x, axis=0))**2; fr = np.fft.rfftfreq(len(x), 0.01)
    return F[fr > 1].sum() / F.sum(), F[fr <= 15].sum() / F.sum()
def run(args):
    sess, seed, params, secs = args
    p = dict(params); h = p.pop("h", 1e-3); hyd = p.pop("hyd", {})
    import fdn_env.hydraulics as H, fdn_env.sessions as S
    base = H.default_actuator_params
    def patched():
        out = list(base())
        for j, ch in hyd.items(): out[int(j)] = replace(out[int(j)], **ch)
        return tuple(out)
    S.default_actuator_params = patched
    from fdn_env.dataset import simulate_episode
    ep = simulate_episode(seed, sess, seconds=secs, config={"physics_dt": h}, params=p)
    w = ep.extras["wrench_true_base"]; tp = ep.extras["tool_position"]; c = ep.extras["contact"]
    R = ep.sensor_rotation; raw = ep.wrench_raw
    base_w = np.concatenate([np.einsum('nij,nj->ni', R, raw[:, :3]), np.einsum('nij,nj->ni', R, raw[:, 3:])], 1)
    f = np.linalg.norm(w[:, :3], axis=1); v = np.linalg.norm(np.diff(tp, axis=0) / 0.01, axis=1)
    return (f"{sess} s{seed} {params}: T {ep.t[-1]:.0f} div {int(ep.metadata['diverged'])} vmax {v.max()*1e3:.0f} mm/s  mean|f|c {f[c].mean():.0f} p99 {np.percentile(f,99):.0f} max {f.max():.0f}"
            f" |m|max {np.abs(w[:,3:]).max():.0f} HFtrue {hf(w)[0]:.2f} HFraw {hf(base_w)[0]:.2f} raw<=15 {hf(base_w)[1]:.2f} cfrac {c.mean():.2f}")
if __name__ == "__main__":
    grid = json.loads(sys.argv[1]); secs = float(sys.argv[2]) if len(sys.argv) > 2 else 60
    seeds = [int(s) for s in sys.argv[3].split(",")] if len(sys.argv) > 3 else [1, 2]
    sessions = sys.argv[4].split(",") if len(sys.argv) > 4 else ["soft", "stiff"]
    jobs = [(s, seed, p, secs) for p in grid for s in sessions for seed in seeds]
    with ProcessPoolExecutor(2) as ex:
        for r in ex.map(run, jobs): print(r, flush=True)
