import sys, json, numpy as np
from fdn_env.sim import GrindingSimulator
from fdn_env.operator import ScriptedOperator
sess = sys.argv[1]; secs = float(sys.argv[2]); params = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
seed = int(params.pop("seed", 1)); t_lo = float(params.pop("t_lo", 0)); every = int(params.pop("every", 100))
cfg = params.pop("cfg", {})
sim = GrindingSimulator(cfg)
params["seconds"] = secs
s = sim.reset(seed, sess, params); sp = sim.session_params
op = ScriptedOperator(sp, np.random.default_rng(sp.operator_seed), sim.surface_height, sp.tool.radius)
for k in range(int(secs/0.01)):
    v, pr = op.command(s); u = sim.tool_velocity_to_valve(v, pr); s = sim.step(u)
    if s.t >= t_lo and k % every == 0:
        a = sim.actuators
        print(f"t {s.t:6.2f} {op.phase[:5]} x {s.tool_position[0]*1e3:7.2f} z {s.tool_position[2]*1e3:6.2f} u {u[0]:+.3f} {u[1]:+.3f} {u[2]:+.3f} "
              f"q {s.qvel[1]:+.4f} {s.qvel[2]:+.4f} {s.qvel[3]:+.4f} pA/pB " + " ".join(f"{x.pressure_a/1e6:5.2f}/{x.pressure_b/1e6:5.2f}" for x in a)
              + f" f {s.wrench_true_base[0]:6.0f} {s.wrench_true_base[2]:6.0f} eng {sim.grinding.engaged_picks}")
    if s.diverged: print("DIVERGED"); break
