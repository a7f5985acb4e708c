"""ForceGrinding-v0 under the true-force PI (as the force records): chamber pressure levels vs depth."""
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np

from fdn_env import kernels as _k
from fdn_env.envs.force_grinding_env import ForceGrindingEnv, normal_force
from policies.force_data import NOMINAL_FORCE_GAIN
from policies.scripted_force import TrueForcePController

env = ForceGrindingEnv(session=sys.argv[1], episode_seconds=30.0, setpoint_range=(50.0, 250.0))
obs, info = env.reset(seed=int(sys.argv[2]))
ctrl = TrueForcePController(gain=NOMINAL_FORCE_GAIN, kp=1.5, ki=0.5)
sim = env.sim
rows = []
while True:
    a, _ = ctrl.predict({"force_setpoint": obs["force_setpoint"], "normal_force": np.array([normal_force(info["wrench"])])})
    obs, r, te, tr, info = env.step(a)
    hs = sim._hs
    rows.append([info["t"], info["depth"], normal_force(info["wrench"]), hs[0, _k.HS_PA], hs[0, _k.HS_PB], hs[1, _k.HS_PA], hs[1, _k.HS_PB], float(info["contact"])])
    if te or tr: break
R = np.array(rows)
for k in range(0, len(R), len(R) // 15):
    t, d, f, pa2, pb2, pa3, pb3, c = R[k]
    print(f"t {t:5.1f} depth {d*1e3:5.1f} mm f {f:6.1f} N | J2 pA {pa2/1e6:6.2f} pB {pb2/1e6:6.2f} dp {(pa2-pb2)/1e6:6.2f} | J3 pA {pa3/1e6:6.2f} pB {pb3/1e6:6.2f} dp {(pa3-pb3)/1e6:6.2f} MPa")
