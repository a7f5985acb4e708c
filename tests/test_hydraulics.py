"""Physics of the valve-controlled hydraulic actuator model (fdn_env.hydraulics / kernels.hydraulic_step).

Each test checks a law or a limit of the lumped-fluid model against a value derived independently of the kernel:
virtual work (torque from pressures), the bulk-modulus definition (closed-chamber compression), the orifice law
at full opening, the spool's first-order lag, cross-piston leakage decay, the relief/cavitation clamps, and the
convergence of a whole-arm trajectory in the physics step. SI units throughout (Pa, m³/s, m, rad, s).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fdn_env.hydraulics import (
    P_MIN,
    P_TANK,
    ActuatorParams,
    HydraulicActuator,
    SupplyParams,
    default_actuator_params,
    supply_pressure,
)

P_S = 18.0e6  # supply pressure of the tests, Pa
IDS = ("J2", "J3", "J4")


def _dl_dq(act: HydraulicActuator, q: float, dq: float = 1e-6) -> float:
    """Stroke per joint angle from the geometry alone (central difference of ``length``); rotary: the swept vane
    angle per joint angle (its displacement plays the role of the areas)."""
    return (act.length(q + dq) - act.length(q - dq)) / (2.0 * dq)


@pytest.mark.parametrize("params", default_actuator_params(), ids=IDS)
def test_moment_arm_matches_finite_difference_of_length(params):
    act = HydraulicActuator(params)
    for q in np.linspace(params.q_nominal - 0.3, params.q_nominal + 0.3, 7):
        h = 1e-6
        fd = (act.length(q + h) - act.length(q - h)) / (2 * h)
        expected = fd if params.kind == "cylinder" else fd * act.area_a
        assert act.moment_arm(q) == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("params", default_actuator_params(), ids=IDS)
def test_equilibrium_pressures_produce_requested_torque(params):
    """set_equilibrium's pressures give the torque by virtual work, τ = (dl/dq)(A_A p_A − A_B p_B), and a closed,
    leak-free valve with the joint at rest holds that torque exactly."""
    act = HydraulicActuator(replace(params, leakage=0.0))
    q = params.q_nominal
    tau_max = abs(act.moment_arm(q)) * act.area_a * P_S  # torque of the supply on the full area
    for frac in (-0.6, -0.1, 0.0, 0.2, 0.6):  # within the actuator's reach (below the relief)
        torque = frac * tau_max
        act.set_equilibrium(q, torque, pressure_b=3.0e6)
        pa, pb = act.pressure_a, act.pressure_b
        assert P_MIN < pa < params.relief and P_MIN < pb < params.relief
        assert _dl_dq(act, q) * (act.area_a * pa - act.area_b * pb) == pytest.approx(torque, rel=1e-6, abs=1e-6)
        for _ in range(20):
            tau = act.step(0.0, q, 0.0, P_S, 1e-3)
        assert tau == pytest.approx(torque, rel=1e-12, abs=1e-9)
        assert (act.pressure_a, act.pressure_b) == (pa, pb)


def test_valve_flow_sign_table():
    act = HydraulicActuator(ActuatorParams())
    q = act.p.q_nominal
    act.set_equilibrium(q, 0.0, pressure_b=5e6)
    pa0, pb0 = act.pressure_a, act.pressure_b
    for _ in range(50):
        act.step(1.0, q, 0.0, 18e6, 1e-3)  # x_v > 0: P->A, B->T
    assert act.pressure_a > pa0 and act.pressure_b < pb0
    act.set_equilibrium(q, 0.0, pressure_b=5e6)
    for _ in range(50):
        act.step(-1.0, q, 0.0, 18e6, 1e-3)  # x_v < 0: P->B, A->T
    assert act.pressure_a < pa0 and act.pressure_b > pb0


def test_dead_band_blocks_small_commands():
    """A steady spool inside the overlap (|x_v| < x_db) passes no flow; just outside it, it does."""
    act = HydraulicActuator(replace(ActuatorParams(), deadband=0.05, leakage=0.0))
    q = act.p.q_nominal
    for u in (0.049, -0.049):
        act.set_equilibrium(q, 0.0, pressure_b=5e6)
        pa0, pb0 = act.pressure_a, act.pressure_b
        for _ in range(300):  # 30 spool time constants: the spool settles at u
            act.step(u, q, 0.0, P_S, 1e-3)
        assert act.spool == pytest.approx(u, rel=1e-6)
        assert (act.pressure_a, act.pressure_b) == (pa0, pb0)
        assert act.flows == (0.0, 0.0)
    act.set_equilibrium(q, 0.0, pressure_b=5e6)
    pa0, pb0 = act.pressure_a, act.pressure_b
    for _ in range(300):
        act.step(0.06, q, 0.0, P_S, 1e-3)
    assert act.flows[0] > 0.0 > act.flows[1]  # 1 % effective opening: P->A and B->T
    assert act.pressure_a > pa0 + 0.1e6 and act.pressure_b < pb0 - 0.1e6


@pytest.mark.parametrize("h_over_tau", [0.01, 0.0025])
def test_spool_lag_has_the_configured_time_constant(h_over_tau):
    """First-order spool lag: a unit command step reaches 1 − e⁻¹ ≈ 63 % at t = τ_spool and 95 % at 3 τ, for any
    physics step well below τ."""
    params = ActuatorParams()
    act = HydraulicActuator(params)
    q = params.q_nominal
    act.set_equilibrium(q, 0.0, pressure_b=5e6)
    assert act.spool == 0.0
    tau = params.tau_spool
    h = h_over_tau * tau
    n = int(round(1.0 / h_over_tau))
    for _ in range(n):
        act.step(1.0, q, 0.0, P_S, h)
    assert act.spool == pytest.approx(1.0 - math.exp(-1.0), abs=0.004)
    for _ in range(2 * n):
        act.step(1.0, q, 0.0, P_S, h)
    assert act.spool == pytest.approx(1.0 - math.exp(-3.0), abs=0.004)


@pytest.mark.parametrize("params", default_actuator_params(), ids=IDS)
def test_pushing_the_piston_into_chamber_a_raises_p_a_by_beta_dv_over_v(params):
    """Closed valve, no leakage: driving the piston into chamber A compresses its oil, dp = −β dV/V, i.e.
    p_A1 − p_A0 = β ln(V_A0 / V_A1) (≈ β ΔV/V_A for a small ΔV); chamber B expands by the same law."""
    act = HydraulicActuator(replace(params, leakage=0.0))
    q0 = params.q_nominal
    act.set_equilibrium(q0, 0.0, pressure_b=5e6)
    pa0, pb0 = act.pressure_a, act.pressure_b
    va0, vb0 = act.chamber_volumes(q0)
    # joint motion that shrinks V_A by 0.3 % in 10 ms
    dy_dq = _dl_dq(act, q0)  # piston travel into chamber B (growing V_A) per joint angle
    dq = -0.003 * va0 / (act.area_a * dy_dq)
    n, h = 1000, 1e-5
    qdot = dq / (n * h)
    for k in range(n):
        act.step(0.0, q0 + k * qdot * h, qdot, P_S, h)
    va1, vb1 = act.chamber_volumes(q0 + dq)
    assert va1 < va0 and vb1 > vb0
    beta = params.beta
    assert act.pressure_a - pa0 == pytest.approx(beta * math.log(va0 / va1), rel=2e-3)
    assert act.pressure_a - pa0 == pytest.approx(beta * (va0 - va1) / va0, rel=5e-3)
    assert act.pressure_b - pb0 == pytest.approx(beta * math.log(vb0 / vb1), rel=2e-3)


@pytest.mark.parametrize("params", default_actuator_params(), ids=IDS)
def test_cross_piston_leakage_equalises_the_chambers_with_its_time_constant(params):
    """Closed valve, joint at rest: the leakage C_il Δp drains Δp as exp(−t/τ) with τ = 1/(C_il β (1/V_A + 1/V_B)),
    and the leaked oil goes from one chamber to the other (V_A p_A + V_B p_B is conserved)."""
    act = HydraulicActuator(params)
    q = params.q_nominal
    act.pressure_a, act.pressure_b = 12e6, 4e6
    va, vb = act.chamber_volumes(q)
    tau = 1.0 / (params.leakage * params.beta * (1.0 / va + 1.0 / vb))
    t_end = 0.5 * tau
    n = 2000
    h = t_end / n
    for _ in range(n):
        act.step(0.0, q, 0.0, P_S, h)
    assert act.delta_p == pytest.approx(8e6 * math.exp(-t_end / tau), rel=1e-3)
    moved = va * (12e6 - act.pressure_a)  # oil volume x β that left chamber A
    assert va * act.pressure_a + vb * act.pressure_b == pytest.approx(va * 12e6 + vb * 4e6, abs=1e-3 * moved)


@pytest.mark.parametrize("params", default_actuator_params(), ids=IDS)
def test_full_opening_no_load_flow_follows_the_orifice_law(params):
    """At full opening with no load (p_A = p_B, so each metering edge sees (p_s − p_T)/2) the valve passes
    Q = q_nom sqrt(Δp_edge / dp_nom) into A and out of B (reversed for a negative command); at p_s − p_T = 2 dp_nom
    that is the rated flow. A very large (hose) volume keeps the chamber pressures constant over the step."""
    act = HydraulicActuator(replace(params, tau_spool=1e-12, hose_volume=1e3, leakage=0.0))
    q = params.q_nominal
    for ps in (2.0 * params.dp_nom + P_TANK, 12e6, 21e6):
        edge = 0.5 * (ps - P_TANK)
        want = params.q_nom * math.sqrt(edge / params.dp_nom)
        for u, sign in ((1.0, 1.0), (-1.0, -1.0)):
            act.pressure_a = act.pressure_b = 0.5 * (ps + P_TANK)
            act.step(u, q, 0.0, ps, 1e-3)
            assert abs(act.spool) == pytest.approx(1.0, abs=1e-8)
            qa, qb = act.flows
            assert qa == pytest.approx(sign * want, rel=1e-5)
            assert qb == pytest.approx(-sign * want, rel=1e-5)
    assert want > params.q_nom  # 21 MPa: above the rated flow (square-root law)
    # the laminar patch below dp_lin joins the turbulent law continuously
    flows = []
    for edge in (params.dp_lin * (1.0 - 1e-9), params.dp_lin * (1.0 + 1e-9)):
        act.pressure_a = act.pressure_b = P_S - edge
        act.step(1.0, q, 0.0, P_S, 1e-3)
        flows.append(act.flows[0])
    assert flows[0] == pytest.approx(flows[1], rel=1e-6)
    assert flows[0] == pytest.approx(params.q_nom * math.sqrt(params.dp_lin / params.dp_nom), rel=1e-5)


@pytest.mark.parametrize("h", [1e-3, 5e-4])
@pytest.mark.parametrize("params", default_actuator_params(), ids=IDS)
def test_dead_headed_chamber_fills_to_supply_without_overshoot(params, h):
    """Stalled piston, valve opened fully: p_A rises monotonically to the supply and p_B falls to the tank, never
    beyond; each step's pressure change is the continuity equation with the valve flow it reports, β Q h / V."""
    act = HydraulicActuator(replace(params, leakage=0.0))
    q = params.q_nominal
    act.set_equilibrium(q, 0.0, pressure_b=5e6)
    va, vb = act.chamber_volumes(q)
    pa_prev, pb_prev = act.pressure_a, act.pressure_b
    for _ in range(int(round(0.5 / h))):
        act.step(1.0, q, 0.0, P_S, h)
        qa, qb = act.flows
        assert act.pressure_a - pa_prev == pytest.approx(params.beta * qa * h / va, rel=1e-9, abs=1e-6)
        assert act.pressure_b - pb_prev == pytest.approx(params.beta * qb * h / vb, rel=1e-9, abs=1e-6)
        assert pa_prev <= act.pressure_a <= P_S and P_TANK <= act.pressure_b <= pb_prev
        pa_prev, pb_prev = act.pressure_a, act.pressure_b
    assert act.pressure_a == pytest.approx(P_S, abs=1e3) and act.pressure_b == pytest.approx(P_TANK, abs=1e3)


@pytest.mark.parametrize("params", default_actuator_params(), ids=IDS)
def test_pressures_never_leave_the_cavitation_and_relief_limits(params):
    """Random valve commands, fast joint motion (held over 0.1 s segments) and a supply up to above the relief
    setting: both chamber pressures stay within [P_MIN, relief] and the torque stays finite."""
    act = HydraulicActuator(params)
    rng = np.random.default_rng(7)
    q0 = params.q_nominal
    q = q0
    act.set_equilibrium(q0, 0.0, pressure_b=5e6)
    hit_relief = hit_floor = False
    h = 1e-3
    for _ in range(40):
        u = float(rng.choice([-1.0, 1.0])) if rng.random() < 0.5 else float(rng.uniform(-1, 1))
        qdot = float(rng.uniform(-1.5, 1.5))
        ps = float(rng.uniform(10e6, 30e6))
        for _ in range(100):
            tau = act.step(u, q, qdot, ps, h)
            q = min(max(q + qdot * h, q0 - 0.3), q0 + 0.3)
            for p in (act.pressure_a, act.pressure_b):
                assert P_MIN <= p <= params.relief
                hit_relief |= p == params.relief
                hit_floor |= p == P_MIN
            assert math.isfinite(tau)
    assert hit_relief and hit_floor  # the fuzz did reach both clamps


def test_oil_column_frequency_in_plausible_band():
    # J2 shoulder with ~55 kg m^2 of arm inertia: the oil-column mode must be a few Hz to a few tens of Hz
    act = HydraulicActuator(default_actuator_params()[0])
    k = act.hydraulic_stiffness(act.p.q_nominal)
    f = math.sqrt(k / 55.0) / (2 * math.pi)
    assert 3.0 < f < 40.0


def test_supply_ripple():
    assert supply_pressure(SupplyParams(pressure=2e7), 0.3) == 2e7
    p = [supply_pressure(SupplyParams(pressure=2e7, ripple=0.02, ripple_hz=225.0), t) for t in np.linspace(0, 0.01, 50)]
    assert max(p) == pytest.approx(2.04e7, rel=2e-3) and min(p) == pytest.approx(1.96e7, rel=2e-3)


def test_invalid_params_raise():
    with pytest.raises(ValueError, match="kind"):
        HydraulicActuator(replace(ActuatorParams(), kind="linear"))
    with pytest.raises(ValueError, match="beta"):
        HydraulicActuator(replace(ActuatorParams(), beta=0.0))
    with pytest.raises(ValueError, match="deadband"):
        HydraulicActuator(replace(ActuatorParams(), deadband=1.0))


def _free_air_trajectory(physics_dt: float) -> np.ndarray:
    """(1000, 3) J2–J4 joint velocities [rad/s] of 10 s of open-loop valve commands, with the block moved out of the
    drum's reach (cutting is chaotic in the step size; this checks the arm + hydraulics integration)."""
    from fdn_env.sim import GrindingSimulator

    sim = GrindingSimulator({"physics_dt": physics_dt})
    sim.reset(3, "soft", {"start": "above", "seconds": 20, "supply_ripple": 0.0, "block_offset_x": -0.6,
                          "block_offset_z": -0.1})
    out = []
    for k in range(1000):
        t = k * sim.dt
        u = np.array([0.25 * math.sin(0.9 * t), -0.2 * math.sin(0.6 * t + 0.5), 0.3 * math.sin(1.3 * t)])
        s = sim.step(u)
        assert not s.diverged
        assert not s.contact and s.removed_volume == 0.0  # really in free air
        out.append(s.qvel[1:4].copy())
    return np.array(out)


def test_halving_the_physics_step_changes_a_10s_trajectory_by_less_than_5_percent():
    a = _free_air_trajectory(0.001)
    b = _free_air_trajectory(0.0005)
    assert np.abs(b).max() > 0.1  # the joints moved
    for j in range(3):
        rel = np.linalg.norm(a[:, j] - b[:, j]) / np.linalg.norm(b[:, j])
        assert rel < 0.05, (j, rel)


def test_seal_friction_is_pressure_dependent_with_a_stribeck_peak():
    act = HydraulicActuator(ActuatorParams())
    q = act.p.q_nominal
    act.set_equilibrium(q, 0.0, pressure_b=2e6)
    low = act.seal_friction_torque(q)
    act.set_equilibrium(q, 0.0, pressure_b=10e6)
    high = act.seal_friction_torque(q)
    assert high > low > 0
    moving = act.seal_friction_torque(q, 1.0)  # far above the Stribeck velocity
    assert high == pytest.approx(act.p.breakaway_ratio * moving, rel=1e-6)
