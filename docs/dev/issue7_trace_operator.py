import sys, json, numpy as np
from fdn_env.sim import GrindingSimulator
from fdn_env.operator import ScriptedOperator
sess = sys.argv[1]; secs = float(sys.argv[2]); params = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
seed = int(params.pop("seed", 1))
sim = GrindingSimulator()
params["seconds"] = secs
s = sim.reset(seed, sess, params); sp = sim.session_params
op = ScriptedOperator(sp, np.random.default_rng(sp.operator_seed), sim.surface_height, sp.tool.radius)
rows = []
for k in range(int(secs/0.01)):
    v, pr = op.command(s); u = sim.tool_velocity_to_valve(v, pr); s = sim.step(u)
    rows.append((s.t, op.phase, *s.tool_position[[0, 2]], *v, *u, *s.wrench_true_base[[0, 2]], *s.qvel[1:4], sim.grinding.engaged_picks))
    if s.diverged: break
r = np.array([x if not isinstance(x, str) else 0 for row in rows for x in row], dtype=object)
for row in rows[::150]:
    t, ph, x, z, vx, vz, u2, u3, u4, fx, fz, q2, q3, q4, eng = row
    print(f"t {t:5.1f} {ph:8s} x {x*1e3:7.2f} z {z*1e3:6.2f} cmd {vx*1e3:5.2f} {vz*1e3:5.2f} u {u2:+.3f} {u3:+.3f} {u4:+.3f} f {fx:6.0f} {fz:6.0f} eng {eng}")
