import numpy as np, mujoco, sys
from dataclasses import replace
from fdn_env.arm_model import ArmGeometry, planar_inverse, build_model
from fdn_env.hydraulics import default_actuator_params, HydraulicActuator
hoses = [float(x) for x in sys.argv[1:4]] if len(sys.argv) > 3 else None
g = ArmGeometry(); q = planar_inverse(g, 0.9, 0.18, 0.0)
ps = default_actuator_params()
if hoses: ps = [replace(p, hose_volume=v) for p, v in zip(ps, hoses)]
acts = [HydraulicActuator(p) for p in ps]
m = build_model(g); d = mujoco.MjData(m); d.qpos[:] = [0, *q, 0, 0]; mujoco.mj_forward(m, d)
M = np.zeros((m.nv, m.nv)); mujoco.mj_fullM(m, d, M)
K = np.diag([a.hydraulic_stiffness(qq) for a, qq in zip(acts, q)])
Mj = M[1:4, 1:4]
w2, V = np.linalg.eig(np.linalg.solve(Mj, K))
print("k_theta", np.diag(K).round(0), "M diag", np.diag(Mj).round(2))
print("modes Hz", np.sort(np.sqrt(w2.real)/(2*np.pi)).round(2))
for a, qq in zip(acts, q):
    print(a.kind, "full speed deg/s", round(np.degrees(a.full_speed(qq, 18e6, 2e6)), 1), "Qnom L/min", round(a.p.q_nom*60000, 1))
