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
R = ep.sensor_rotation; raw = ep.wrench_raw
b = np.concatenate([np.einsum('nij,nj->ni', R, raw[:, :3]), np.einsum('nij,nj->ni', R, raw[:, 3:])], 1)
sl = slice(int(0.3*len(w)), int(0.9*len(w)))
for name, x in (("true", w[sl]), ("sensor", b[sl])):
    x = x - x.mean(0); F = np.abs(np.fft.rfft(x, axis=0))**2; fr = np.fft.rfftfreq(len(x), 0.01)
    print(name, " ".join(f"{lo}-{hi}:{F[(fr>=lo)&(fr<hi),0].sum()/F[:,0].sum():.2f}/{F[(fr>=lo)&(fr<hi),2].sum()/F[:,2].sum():.2f}" for lo, hi in [(0,1),(1,6),(6,10),(10,15),(15,20),(20,30),(30,50)]))
