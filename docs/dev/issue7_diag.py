import sys, json, numpy as np
from fdn_env.dataset import simulate_episode
sess = sys.argv[1]; secs = float(sys.argv[2]); params = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
h = float(params.pop("h", 1e-3)); seed = int(params.pop("seed", 1))
ep = simulate_episode(seed, sess, seconds=secs, config={"physics_dt": h}, params=params)
w = ep.extras["wrench_true_base"]; tp = ep.extras["tool_position"]; c = ep.extras["contact"]; qv = ep.extras["qvel_true"]
vel = np.diff(tp, axis=0)/0.01
sp = ep.metadata["session_params"]; print("tool", sp["tool"]); print("mat", {k: round(v,6) if isinstance(v,float) else v for k,v in sp["material"].items()})
n = 12
f = np.linalg.norm(w[:, :3], axis=1)
for t0 in np.arange(0, secs, secs/n):
    sl = (ep.t >= t0) & (ep.t < t0 + secs/n)
    print(f"t {t0:5.1f} f {f[sl].mean():6.1f}±{f[sl].std():5.1f} max {f[sl].max():6.0f} | vx rms {vel[sl[:-1],0].std()*1e3:6.1f} vz rms {vel[sl[:-1],2].std()*1e3:6.1f} mm/s | qd2-4 rms {qv[sl,1].std():.4f} {qv[sl,2].std():.4f} {qv[sl,3].std():.4f} | c {c[sl].mean():.2f}")
for j, name in ((1,'q2'),(2,'q3'),(3,'q4')):
    x = qv[len(qv)//2:, j]; x = x - x.mean(); F = np.abs(np.fft.rfft(x))**2; fr = np.fft.rfftfreq(len(x), 0.01)
    print(name, "peak Hz", fr[np.argmax(F)].round(2))
