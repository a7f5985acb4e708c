import sys, json, numpy as np
from dataclasses import replace
sess = sys.argv[1]; secs = float(sys.argv[2]); params = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
seed = int(params.pop("seed", 1)); hyd = params.pop("hyd", {})
import fdn_env.hydraulics as H, fdn_env.sessions as S
base = H.default_actuator_params
def patched():
    out = list(base())
    for j, ch in hyd.items(): out[int(j)] = replace(out[int(j)], **ch)
    return tuple(out)
S.default_actuator_params = patched
from fdn_env.dataset import simulate_episode
ep = simulate_episode(seed, sess, seconds=secs, params=params)
w = ep.extras["wrench_true_base"]; c = ep.extras["contact"]
print("tool", {k: ep.metadata["session_params"]["tool"][k] for k in ("n_strips", "lacing", "n_teeth")})
x = w[c] - w[c].mean(0); F = np.abs(np.fft.rfft(x, axis=0))**2; fr = np.fft.rfftfreq(len(x), 0.01)
print("in-contact band shares per channel fx fy fz mx my mz")
for lo, hi in [(0,1),(1,3),(3,6),(6,10),(10,15),(15,20),(20,25),(25,30),(30,40),(40,50)]:
    s = (fr>=lo)&(fr<hi); print(f"{lo:2d}-{hi:2d} Hz: " + " ".join(f"{F[s,j].sum()/F[:,j].sum():.2f}" for j in range(6)))
pk = fr[np.argsort(F[:,0])[-8:]]; print("fx peaks", np.sort(pk).round(2))
