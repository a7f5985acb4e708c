"""Tests of the valve-controlled hydraulic actuator model (fdn_env.hydraulics) and its coupling stability."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fdn_env.hydraulics import ActuatorParams, HydraulicActuator, SupplyParams, default_actuator_params, supply_pressure


@pytest.mark.parametrize("params", default_actuator_params())
def test_moment_arm_matches_finite_difference_of_length(params):
    act = HydraulicActuator(params)
    for q in np.linspace(params.q_nominal - 0.3, params.q_nominal + 0.3, 7):
        h = 1e-6
        fd = (act.length(q + h) - act.length(q - h)) / (2 * h)
        expected = fd if params.kind == "cylinder" else fd * act.area_a
        assert act.moment_arm(q) == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("params", default_actuator_params())
def test_equilibrium_pressures_produce_requested_torque(params):
    act = HydraulicActuator(params)
    q = params.q_nominal
    for torque in (-400.0, -50.0, 0.0, 120.0, 700.0):
        act.set_equilibrium(q, torque, pressure_b=3.0e6)
        tau = act.step(0.0, q, 0.0, 18e6, 1e-3)  # closed valve, no motion: the torque must hold
        assert tau == pytest.approx(torque, abs=1e-3 * max(1.0, abs(torque)) + 0.05)
        assert act.pressure_a > 0 and act.pressure_b > 0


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


def test_dead_band_blocks_small_commands_and_spool_lags():
    act = HydraulicActuator(replace(ActuatorParams(), deadband=0.05, leakage=0.0))
    q = act.p.q_nominal
    act.set_equilibrium(q, 0.0, pressure_b=5e6)
    pa0 = act.pressure_a
    for _ in range(200):
        act.step(0.04, q, 0.0, 18e6, 1e-3)
    assert act.pressure_a == pytest.approx(pa0, rel=1e-9)
    act.spool = 0.0
    act.step(1.0, q, 0.0, 18e6, 1e-3)
    assert 0.0 < act.spool < 0.2  # first-order lag, tau ~ 12 ms


def test_piston_motion_compresses_chamber_a():
    act = HydraulicActuator(ActuatorParams())
    q = act.p.q_nominal
    act.set_equilibrium(q, 0.0, pressure_b=5e6)
    pa0 = act.pressure_a
    qdot = 0.01 * math.copysign(1.0, act.moment_arm(q))  # rod extends: V_A grows -> p_A falls
    act.step(0.0, q, qdot, 18e6, 1e-3)
    assert act.pressure_a < pa0
    assert act.rod_velocity > 0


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


def _free_air_trajectory(physics_dt: float) -> np.ndarray:
    from fdn_env.sim import GrindingSimulator

    sim = GrindingSimulator({"physics_dt": physics_dt})
    sim.reset(3, "soft", {"start": "above", "seconds": 20, "supply_ripple": 0.0})
    out = []
    for k in range(1000):  # 10 s of open-loop valve commands
        t = k * sim.dt
        u = np.array([0.25 * math.sin(0.9 * t), -0.2 * math.sin(0.6 * t + 0.5), 0.3 * math.sin(1.3 * t)])
        s = sim.step(u)
        assert not s.diverged
        out.append(s.qvel[1:4].copy())
    return np.array(out)


def test_halving_the_physics_step_changes_a_10s_trajectory_by_less_than_5_percent():
    a = _free_air_trajectory(0.001)
    b = _free_air_trajectory(0.0005)
    rel = np.linalg.norm(a - b) / np.linalg.norm(b)
    assert rel < 0.05, rel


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
