"""Physics balances of the simulator (issue 7 acceptance): statics under contact, the hydraulic energy ledger and the
oil-column modes.

Each test compares quantities that come from different parts of the model (the grinding wrench and MuJoCo's
Jacobians against the chamber pressures and the linkage geometry; the valve flows against the joint work and the
stored oil energy; a mode predicted from MuJoCo's mass matrix against one measured in a time response), so a
wrong moment transfer, moment arm, flow, area, volume or bulk modulus breaks a balance. Units SI throughout.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

import fdn_env.sim as sim_module
from fdn_env import kernels
from fdn_env.hydraulics import P_MIN, P_TANK, HydraulicActuator
from fdn_env.operator import ScriptedOperator
from fdn_env.sim import GrindingSimulator

H = 1e-3  # physics step, s


# ---------------------------------------------------------------------------------------------- helpers
def _dl_dq(act: HydraulicActuator, q: float, dq: float = 1e-6) -> float:
    """Actuator stroke per joint angle from the geometry alone: central difference of the cylinder length l(q)
    [m/rad] (rotary: of the swept vane angle, -; its displacement D_r plays the role of the areas)."""
    return (act.length(q + dq) - act.length(q - dq)) / (2.0 * dq)


def _torque_from_pressures(act: HydraulicActuator, q: float, pa: float, pb: float) -> float:
    """Joint torque [Nm] of chamber pressures pa, pb [Pa] by virtual work: τ = (dl/dq)(A_A p_A - A_B p_B)."""
    return _dl_dq(act, q) * (act.area_a * pa - act.area_b * pb)


def _stored_energy(act: HydraulicActuator, q: float, pa: float, pb: float) -> float:
    """Elastic energy of the oil in both chambers [J] at joint angle q (geometric volumes V_A, V_B).

    The lumped continuity (V/β) ṗ = Q - V̇ is exact mass conservation for an oil of constant bulk modulus,
    ρ = ρ₀ e^{p/β}; that oil's elastic energy is U = β V (e^{p/β} - 1 - p/β) = V p²/(2β) (1 + p/(3β) + …), whose
    rate in a closed chamber is exactly -p V̇ (the plain V p²/(2β) is off by O(p/2β) of the piston work)."""
    va, vb = act.chamber_volumes(q)
    beta = act.p.beta
    return beta * (va * (math.expm1(pa / beta) - pa / beta) + vb * (math.expm1(pb / beta) - pb / beta))


class _PhysicsStepRecorder:
    """Stand-in for the ``mujoco`` module inside ``fdn_env.sim`` whose ``mj_step`` records, around each physics step
    of the simulator's Python tick loop (``sim._mj_fn = 0``), the terms of the J2–J4 joint-space force balance.

    Per step (rows of :attr:`rows`, all Nm, J2..J4): hydraulic torque from the chamber pressures and the linkage
    geometry, the contact wrench mapped with ``mj_jac`` at the drum centre (force and moment about the drum centre as
    the grinding model reports them), ``qfrc_bias``, the dry-friction constraint force, ``qfrc_passive``, the
    seal-friction level ``frictionloss``; plus |F| of the contact [N].
    """

    def __init__(self, sim: GrindingSimulator):
        self.sim = sim
        m = sim.model
        self.gid = m.body("grinder").id
        self.sid = m.site("drum_center").id
        self.jacp = np.zeros((3, m.nv))
        self.jacr = np.zeros((3, m.nv))
        self.rows: list[np.ndarray] = []
        self.max_friction_ratio = 0.0
        self.other_constraints = 0

    def __getattr__(self, name):
        return getattr(mujoco, name)

    def mj_step(self, m, d):
        sim = self.sim
        q = d.qpos[1:4].copy()
        hs = sim._hs  # packed hydraulic state after this physics step's hydraulics (what qfrc_applied was made from)
        tau_h = [_torque_from_pressures(a, float(q[j]), float(hs[j, kernels.HS_PA]), float(hs[j, kernels.HS_PB]))
                 for j, a in enumerate(sim.actuators)]
        w = np.array(sim.grinding.wrench)  # this step's cutting wrench on the drum, base frame, about its centre
        c = d.site_xpos[self.sid].copy()
        mujoco.mj_step(m, d)  # forward at q (bias, constraint forces, kinematics stay at q), then integrate
        mujoco.mj_jac(m, d, self.jacp, self.jacr, c, self.gid)
        jtw = self.jacp.T @ w[:3] + self.jacr.T @ w[3:]
        fl = m.dof_frictionloss[1:4].copy()
        fr = d.qfrc_constraint[1:4].copy()
        for i in range(d.nefc):  # only the seal-friction rows of J2..J4 may act (no joint limit, no contact)
            if d.efc_type[i] != mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF or d.efc_id[i] not in (1, 2, 3):
                self.other_constraints += 1
        self.max_friction_ratio = max(self.max_friction_ratio, float(np.max(np.abs(fr) / fl)))
        self.rows.append(np.concatenate([tau_h, jtw[1:4], d.qfrc_bias[1:4], fr, d.qfrc_passive[1:4], fl,
                                         [np.linalg.norm(w[:3])]]))


# ---------------------------------------------------------------------------------------------- 1. statics
def test_contact_wrench_is_carried_by_hydraulic_torque_quasi_statically(monkeypatch):
    """Quasi-static statics of J2–J4 with the drum in the slot: Jᵀ W = -(τ_hyd - τ_bias + τ_friction + τ_damping).

    Operator-driven slot start (soft, seed 3): two 2 s windows of the slow traverse (~1 mm/s feed) with the drum
    cutting the slot's end wall. Time-averaged over a window the
    inertial term ⟨M q̈⟩ ≈ Δ(M q̇)/T is negligible (the arm creeps at mm/s; only the mount's small vibration
    remains), so the averaged contact torque Jᵀ W (the
    grinding model's drum-centre wrench through MuJoCo's ``mj_jac`` at the drum centre) must equal minus the sum of
    the hydraulic torque (chamber pressures × linkage moment arm), the gravity/bias torque ``qfrc_bias``, the seal
    friction (MuJoCo's dry-friction constraint force, checked to stay inside the seal-friction band
    ``frictionloss``) and the viscous seal damping (``qfrc_passive``). Asserted within 5 % of the hydraulic torque
    (the acceptance criterion) and, as the well-conditioned check of the contact mapping (gravity dominates τ_hyd of
    J2/J3), within 5 % of the largest contact torque: a cutting moment left untransferred from the drum centre to
    the grinder's centre of mass (where ``xfrc_applied`` acts) breaks it (6–11 %; 11–15 % of τ_hyd on J4).
    """
    sim = GrindingSimulator()
    s = sim.reset(3, "soft", {"start": "slot", "seconds": 14})
    sp = sim.session_params
    op = ScriptedOperator(sp, np.random.default_rng(sp.operator_seed), sim.surface_height, sp.tool.radius)
    rec = _PhysicsStepRecorder(sim)
    sim._mj_fn = 0  # the simulator's Python tick loop (equal to the compiled tick, tests/test_kernels.py)
    monkeypatch.setattr(sim_module, "mujoco", rec)
    phases, contact = [], []
    for _ in range(1200):
        v, pitch_rate = op.command(s)
        s = sim.step(sim.tool_velocity_to_valve(v, pitch_rate))
        phases.append(op.phase)
        contact.append(s.contact)
    monkeypatch.undo()
    rows = np.array(rec.rows)
    assert rows.shape == (12000, 19)
    assert rec.other_constraints == 0
    assert rec.max_friction_ratio <= 1.0 + 1e-6, "friction constraint force outside the seal-friction band"

    report = []
    for name, t0, phase in (("early feed", 6.0, "traverse"), ("late feed", 9.0, "traverse")):
        ticks = slice(int(round(t0 / 0.01)), int(round((t0 + 2.0) / 0.01)))
        assert set(phases[ticks]) == {phase}, f"{name}: window not in the {phase} phase"
        assert np.mean(contact[ticks]) > 0.9, f"{name}: drum not engaged ({np.mean(contact[ticks]):.0%} of ticks)"
        mean = rows[int(round(t0 / H)):int(round((t0 + 2.0) / H))].mean(axis=0)
        tau_h, jtw, bias, fric, damp = mean[0:3], mean[3:6], mean[6:9], mean[9:12], mean[12:15]
        assert mean[18] > 10.0, f"{name}: mean contact force {mean[18]:.1f} N, not a loaded contact"
        residual = jtw + (tau_h - bias + fric + damp)
        pct_tau = 100.0 * np.abs(residual) / np.abs(tau_h)
        pct_contact = 100.0 * np.abs(residual) / np.max(np.abs(jtw))
        msg = (f"{name} window {t0:.1f}-{t0 + 2:.1f} s, |F| {mean[18]:.1f} N: JᵀW {np.round(jtw, 2)} Nm, "
               f"τ_hyd {np.round(tau_h, 1)}, bias {np.round(bias, 1)}, friction {np.round(fric, 2)}, "
               f"damping {np.round(damp, 2)}, residual {np.round(residual, 3)} Nm = {np.round(pct_tau, 2)} % of "
               f"τ_hyd, {np.round(pct_contact, 2)} % of max |JᵀW|")
        report.append(msg)
        assert np.all(pct_tau < 5.0), msg
        assert np.all(pct_contact < 5.0), msg
    print("\n" + "\n".join(report))


# ---------------------------------------------------------------------------------------------- 2. energy
def _energy_ledger(act: HydraulicActuator, p_s: float):
    """Drive one standalone actuator through three phases with a prescribed joint motion; returns the cumulative
    energy terms (dict of (n,) arrays, J), the phase boundaries (step indices) and the pressure range seen.

    A (0–4 s): q = q_c - A cos ωt (two 0.5 Hz cycles, ±25 % of the stroke or half the valve's reach) with a valve
    command of velocity feed-forward plus a 3.3 Hz dither (meter-in/meter-out, flow reversals through the dead
    band). B (4–6 s): valve closed, a ±0.2 mm (rotary: ±2 mrad) 3 Hz oscillation on the oil column
    (mechanical work ↔ compression energy). C (6–8 s): joint held, valve open 0.3 for 0.5 s (A to supply, B to
    tank), then closed: leak-down (compression energy → leakage loss).
    """
    q_c = float(act.p.q_nominal)
    dl = _dl_dq(act, q_c)
    w = 2.0 * math.pi * 0.5
    qdot_max = act.full_speed(q_c, p_s, 4.0e6)
    amp = min(0.25 * act.p.stroke / abs(dl), 0.5 * qdot_max / w)
    amp_b = (2.0e-4 if act.kind == "cylinder" else 2.0e-3) / abs(dl)
    act.set_equilibrium(q_c - amp, 0.0, 0.3 * p_s)
    n = 8000
    keys = ("supply", "metering", "mechanical", "leakage", "stored")
    cum = {k: np.zeros(n) for k in keys}
    gross = {k: np.zeros(n) for k in keys}  # cumulative Σ |increment| (the energy throughput of each term)
    e0 = _stored_energy(act, q_c - amp, act.pressure_a, act.pressure_b)
    tot = dict.fromkeys(keys, 0.0)
    g = dict.fromkeys(keys, 0.0)
    p_lo, p_hi = math.inf, -math.inf
    for k in range(n):
        t = k * H
        if t < 4.0:
            q, qd = q_c - amp * math.cos(w * t), amp * w * math.sin(w * t)
            u = 1.2 * math.copysign(1.0, dl) * qd / qdot_max + 0.1 * math.sin(2.0 * math.pi * 3.3 * t)
        elif t < 6.0:
            wb = 2.0 * math.pi * 3.0
            q, qd = q_c - amp + amp_b * math.sin(wb * (t - 4.0)), amp_b * wb * math.cos(wb * (t - 4.0))
            u = 0.0
        else:
            q, qd = q_c - amp, 0.0
            u = 0.3 if t < 6.5 else 0.0
        tau = act.step(u, q, qd, p_s, H)
        pa, pb = act.pressure_a, act.pressure_b
        qa, qb = act.flows  # the valve flows into A and B over this step, m³/s
        if act.spool >= 0.0:  # P→A, B→T
            q_p, q_t, p_in, p_out = qa, -qb, pa, pb
        else:  # P→B, A→T
            q_p, q_t, p_in, p_out = qb, -qa, pb, pa
        de = {
            "supply": H * (p_s * q_p - P_TANK * q_t),
            "metering": H * ((p_s - p_in) * q_p + (p_out - P_TANK) * q_t),
            "mechanical": H * tau * qd,
            "leakage": H * act.p.leakage * (pa - pb) ** 2,
            "stored": _stored_energy(act, q, pa, pb) - e0 - tot["stored"],
        }
        for key in keys:
            tot[key] += de[key]
            g[key] += abs(de[key])
            cum[key][k] = tot[key]
            gross[key][k] = g[key]
        p_lo, p_hi = min(p_lo, pa, pb), max(p_hi, pa, pb)
    return cum, gross, (0, 4000, 6000, n), (p_lo, p_hi)


def test_hydraulic_energy_ledger_closes():
    """Energy delivered by the supply = joint work + metering loss + leakage loss + Δ stored compression energy.

    Standalone J2, J3 (cylinders) and J4 (rotary) actuators with a session's parameters, a prescribed joint motion
    and a varying valve command (see :func:`_energy_ledger`), 1 ms steps. Supply power p_s Q_P - p_T Q_T from the
    valve flows the state records; metering (orifice) loss Δp_edge·Q per metering edge; leakage C_il (p_A - p_B)²;
    joint work ∫ τ q̇ dt with the torque the kernel returns; stored energy Σ V p²/(2β) with the geometric chamber
    volumes. Pressures are checked to stay off the relief and cavitation clamps (no relief loss to account for).

    Closure over the 8 s run within 2 % of the supply energy (acceptance), and within each phase the running ledger
    stays within 2 % of the phase's largest energy throughput — the phases are built so that each term dominates
    somewhere (metering and work in A, work ↔ compression in B, compression → leakage in C), so a missing, wrongly
    signed or wrongly scaled term (flow, area, volume, β, leakage) breaks the ledger. The lumped continuity
    ``(V/β) ṗ = Q - A ẏ`` splits p Q exactly into piston work and ∫ (V/β) p dp; with the oil's elastic energy as a
    state function (:func:`_stored_energy`) the ledger leaves the elastic energy the flows carry, Σ Q p²/(2β)
    (O(p/2β) of the flow power, a few tenths of a percent), which the p·Q convention of the supply/metering terms
    does not count.
    """
    sim = GrindingSimulator()
    sim.reset(5, "soft", {"start": "slot", "seconds": 20})
    p_s = float(sim.session_params.supply.pressure)
    report = []
    for name, a in zip(("J2", "J3", "J4"), sim.actuators, strict=True):
        act = HydraulicActuator(a.p)
        cum, gross, bounds, (p_lo, p_hi) = _energy_ledger(act, p_s)
        assert P_MIN < p_lo and p_hi < act.p.relief, f"{name}: pressure clamp reached ({p_lo:.3g}..{p_hi:.3g} Pa)"
        residual = cum["supply"] - (cum["mechanical"] + cum["metering"] + cum["leakage"] + cum["stored"])
        closure = 100.0 * residual[-1] / cum["supply"][-1]
        phase_pct = []
        for i0, i1 in zip(bounds[:-1], bounds[1:], strict=True):
            base = residual[i0 - 1] if i0 > 0 else 0.0
            thr = max(gross[k][i1 - 1] - (gross[k][i0 - 1] if i0 > 0 else 0.0) for k in gross)
            phase_pct.append(100.0 * np.max(np.abs(residual[i0:i1] - base)) / thr)
        totals = {k: round(float(v[-1]), 1) for k, v in cum.items()}
        msg = (f"{name}: {totals} J, closure {closure:+.4f} % of supply, worst running residual per phase "
               f"A/B/C {np.round(phase_pct, 3)} % of the phase throughput, p {p_lo / 1e6:.2f}..{p_hi / 1e6:.2f} MPa")
        report.append(msg)
        assert abs(closure) < 2.0, msg
        assert max(phase_pct) < 2.0, msg
    print("\n" + "\n".join(report))


# ---------------------------------------------------------------------------------------------- 3. oil column
def _prony_natural_frequency(x: np.ndarray, h: float) -> float:
    """Undamped natural frequency [Hz] of the oscillation in ``x`` (sampled every ``h`` s): least-squares fit of the
    recurrence x[n+1] = c1 x[n] + c2 x[n-1] + c3 x[n-2] + c0 (a damped oscillation plus a slow exponential and an
    offset, e.g. leak-down), then the complex pole pair z = e^{(-σ ± iω_d) h}: f = |ln z| / (2π h) = √(σ² + ω_d²)/2π."""
    a = np.column_stack([x[2:-1], x[1:-2], x[:-3], np.ones(len(x) - 3)])
    c1, c2, c3, _ = np.linalg.lstsq(a, x[3:], rcond=None)[0]
    z = np.roots([1.0, -c1, -c2, -c3])
    z = z[np.abs(z.imag) > 1e-9]
    assert z.size == 2, f"no oscillating pole pair in the response (poles {np.roots([1.0, -c1, -c2, -c3])})"
    return float(abs(np.log(z[0]))) / (2.0 * math.pi * h)


def _zero_crossing_frequency(x: np.ndarray, h: float) -> float:
    """Frequency [Hz] of ``x`` from its zero crossings (linear interpolation), first to last."""
    s = np.signbit(x)
    i = np.nonzero(s[1:] != s[:-1])[0]
    tz = (i + x[i] / (x[i] - x[i + 1])) * h
    return (len(tz) - 1) / (2.0 * (tz[-1] - tz[0]))


def test_oil_column_modes_match_the_mass_matrix():
    """Each hydraulic joint's oil-column mode f = √(k_h / J_eff) / 2π from MuJoCo's own inertia, measured.

    Prediction: k_h = β (A_A²/V_A + A_B²/V_B) (dl/dq)² (rotary: β D² (1/V_A + 1/V_B)) with the session's β, areas,
    geometric chamber volumes and the linkage's dl/dq at the settled slot pose; J_eff = M_ii of ``mj_fullM``.
    M_ii is the inertia felt by joint i with every other DoF held, so the measurement holds them: a huge
    ``dof_damping`` (1e8 N·m·s/rad, integrated implicitly by MuJoCo's implicitfast — a lock that neither
    destabilises nor adds stiffness) on all other DoFs (J1, the other two hydraulic joints, J5, J6 and the six mount
    joints). In the free arm the three oil columns and the elastomer mount couple strongly (M_23 ≈ 0.6 √(M_22 M_33)),
    so neither M_ii nor the Schur complement 1/(M⁻¹)_ii would give its modes; those are reported for reference.

    Measurement: valve closed (command 0), seal friction and viscous damping of the tested joint off (they are not
    part of the undamped oil-column formula; friction would stick the joint at this amplitude), cross-port leakage
    on; chamber pressures in equilibrium with gravity, then a 0.02 rad/s velocity kick; 2 s of the joint
    acceleration (which, unlike the velocity, carries no leak-down creep) → natural frequency from a two-pole Prony
    fit (damped frequency from zero crossings reported). Asserted within 15 %; a wrong β, area, volume or moment
    arm in the pressure dynamics shifts f as √ of the error. (The hanging tool's gravity stiffness, ~65 N·m/rad on
    J4, is not in k_h: it puts J4's measured mode ~0.8 % above the prediction.)
    """
    sim = GrindingSimulator()
    sim.reset(3, "soft", {"start": "slot", "seconds": 20})
    m, d = sim.model, sim.data
    q0 = d.qpos.copy()
    ctrl0 = d.ctrl.copy()
    p_s = float(sim.supply.pressure)
    mujoco.mj_forward(m, d)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass)
    m_inv = np.linalg.inv(mass)
    pred, meas, damped, schur, stiff = [], [], [], [], []
    for j, a in enumerate(sim.actuators):
        i = 1 + j
        act = HydraulicActuator(a.p)
        qi = float(q0[i])
        va, vb = act.chamber_volumes(qi)
        dl = _dl_dq(act, qi)
        k_h = act.p.beta * dl * dl * (act.area_a**2 / va + act.area_b**2 / vb)
        stiff.append(k_h)
        pred.append(math.sqrt(k_h / mass[i, i]) / (2.0 * math.pi))
        schur.append(math.sqrt(k_h * m_inv[i, i]) / (2.0 * math.pi))

        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        d.ctrl[:] = ctrl0
        m.dof_frictionloss[:] = 0.0
        m.dof_damping[:] = 1e8
        m.dof_damping[i] = 0.0
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = d.qfrc_bias  # the held DoFs need no holding force (no drift through the lock)
        act.set_equilibrium(qi, float(d.qfrc_bias[i]), 0.3 * p_s)
        d.qvel[i] = 0.02
        acc = np.zeros(2000)
        for n in range(acc.size):
            d.qfrc_applied[i] = act.step(0.0, float(d.qpos[i]), float(d.qvel[i]), p_s, H)
            mujoco.mj_step(m, d)
            acc[n] = d.qacc[i]
        held = np.delete(np.abs(d.qpos - q0), i)
        assert held.max() < 1e-4, f"J{i + 1}: held DoFs moved {held.max():.2e}"
        meas.append(_prony_natural_frequency(acc, H))
        damped.append(_zero_crossing_frequency(acc, H))
    w2 = np.linalg.eigvals(np.linalg.solve(mass[1:4, 1:4], np.diag(stiff))).real
    coupled = np.sort(np.sqrt(w2)) / (2.0 * math.pi)
    err = 100.0 * (np.array(meas) / np.array(pred) - 1.0)
    msg = (f"oil-column modes J2/J3/J4: predicted √(k_h/M_ii)/2π {np.round(pred, 2)} Hz, measured (Prony, natural) "
           f"{np.round(meas, 2)} Hz, damped (zero crossings) {np.round(damped, 2)} Hz, error {np.round(err, 2)} %; "
           f"for reference Schur 1/(M⁻¹)_ii {np.round(schur, 2)} Hz, "
           f"coupled J2–J4 (mount rigid) {np.round(coupled, 2)} Hz")
    print("\n" + msg)
    assert np.all(np.abs(err) < 15.0), msg


def test_load_pressure_channel_gives_the_cylinder_force_where_delta_p_does_not():
    """``SimConfig.actuation_signal="load"``: the J2–J4 pressure channels report p_A − (A_B/A_A) p_B, so
    ``A_A u`` is the actuator force (× moment arm: the joint torque) whatever the chamber-pressure level; the
    differential channel misses it by ``(A_A − A_B) p_B`` on the asymmetric cylinders (the vane wrist: no
    difference). Checked on the held arm after reset (transducers settled), against the actuators' own state."""
    errs = {}
    for signal in ("differential", "load"):
        sim = GrindingSimulator({"actuation_signal": signal})
        sim.reset(3, "soft", {"start": "slot", "seconds": 5})
        reading, torque = np.zeros(3), np.zeros(3)
        for _ in range(100):  # 1 s held: average out the transducer noise
            s = sim.step(np.zeros(3))
            u = s.dp - sim.sensors.dp_offset  # the reading without the transducers' zero offsets
            for j, a in enumerate(sim.actuators):
                r = a.moment_arm(float(sim.data.qpos[1 + j]))
                reading[j] += a.area_a * r * u[1 + j] / 100
                torque[j] += a.force() * r / 100
        errs[signal] = (reading - torque) / np.maximum(np.abs(torque), 50.0)  # J4 holds ~0 Nm
    assert np.all(np.abs(errs["load"]) < 0.03), errs["load"]
    assert np.all(np.abs(errs["differential"][:2]) > 0.2), errs["differential"]  # J2, J3: the p_B level
    assert abs(errs["differential"][2]) < 0.03  # J4 vane: Δp is the load pressure


def test_actuation_signal_is_validated_and_recorded():
    import pytest

    with pytest.raises(ValueError, match="actuation_signal"):
        sim_module.SimConfig(actuation_signal="chamber")
    from fdn_env.dataset import simulate_episode

    ep = simulate_episode(seed=2, session="soft", seconds=1.0, config={"actuation_signal": "load"})
    assert ep.metadata["u_kind"] == "load_pressure_pa"
    assert simulate_episode(seed=2, session="soft", seconds=1.0).metadata["u_kind"] == "differential_pressure_pa"
