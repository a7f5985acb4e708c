"""Tests of the MuJoCo grinding simulator (fdn_env.sim, fdn_env.arm_model, fdn_env.sensors)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fdn_env.arm_model import ArmGeometry, build_model, planar_forward, planar_inverse, planar_jacobian
from fdn_env.sensors import Decimator, SensorParams, SensorSuite, fir_taps, line_coefficients
from fdn_env.sessions import sample_session
from fdn_env.sim import GrindingSimulator, SimConfig


@pytest.fixture(scope="module")
def sim():
    return GrindingSimulator()


def test_model_options_and_structure():
    m = build_model()
    assert m.opt.timestep == pytest.approx(0.001)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.njnt == 6 and m.nu == 3
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)  # no MuJoCo cutting contacts
    # joint ranges are in radians (compiler angle="radian")
    assert m.jnt_range[m.joint("J2").id][1] == pytest.approx(1.2)


def test_planar_kinematics_match_mujoco():
    geom = ArmGeometry()
    m = build_model(geom)
    d = mujoco.MjData(m)
    q = (-0.9, 1.5, -0.55)
    d.qpos[1:4] = q
    mujoco.mj_forward(m, d)
    x, z, pitch = planar_forward(geom, *q)
    np.testing.assert_allclose(d.site("drum_center").xpos, [x, 0.0, z], atol=1e-9)
    # F/T origin to drum centre ~0.23 m, drum contact ~0.3 m from the sensor
    dist = np.linalg.norm(d.site("drum_center").xpos - d.site("ft").xpos)
    assert dist + geom.drum_radius == pytest.approx(0.305, abs=0.01)
    q_back = planar_inverse(geom, x, z, pitch)
    np.testing.assert_allclose(q_back, q, atol=1e-9)
    jac = planar_jacobian(geom, *q)
    eps = 1e-7
    for j in range(3):
        dq = np.array(q, dtype=float)
        dq[j] += eps
        num = (np.array(planar_forward(geom, *dq)) - np.array([x, z, pitch])) / eps
        np.testing.assert_allclose(jac[:, j], num, atol=1e-5)


def test_xfrc_wrench_is_seen_by_the_ft_sensor_with_the_documented_sign():
    m = build_model()
    d = mujoco.MjData(m)
    d.qpos[1:4] = (-0.9, 1.5, -0.6)
    gid = m.body("grinder").id
    drum = m.site("drum_center").id
    ft = m.site("ft").id

    def hold_and_read(force):
        d.xfrc_applied[:] = 0
        mujoco.mj_forward(m, d)
        p = d.site_xpos[drum].copy()
        torque = np.cross(p - d.xipos[gid], force)
        d.xfrc_applied[gid, :3] = force
        d.xfrc_applied[gid, 3:] = torque
        qf = np.zeros(m.nv)
        mujoco.mj_applyFT(m, d, force, torque, d.xipos[gid], gid, qf)
        d.qfrc_applied[:] = d.qfrc_bias - qf  # static: no acceleration
        mujoco.mj_forward(m, d)
        rot = d.site_xmat[ft].reshape(3, 3)
        return rot @ d.sensordata[:3], rot @ d.sensordata[3:], p - d.site_xpos[ft]

    f0, m0, _ = hold_and_read(np.zeros(3))
    assert f0[2] > 100.0  # the tool weight hangs on the sensor
    force = np.array([120.0, 15.0, 40.0])
    f1, m1, r = hold_and_read(force)
    np.testing.assert_allclose(f1 - f0, -force, atol=1e-6)
    np.testing.assert_allclose(m1 - m0, -np.cross(r, force), atol=1e-6)


def test_reset_is_deterministic_and_restores_the_block(sim):
    def run(seed):
        s = sim.reset(seed, "soft", {"seconds": 10})
        pristine = sim.block_height_map()
        out = [s]
        v = np.array([-1.5e-3, 0.0])
        for _ in range(400):
            out.append(sim.step(sim.tool_velocity_to_valve(v)))
        return pristine, out

    p1, a = run(11)
    assert a[-1].removed_volume > 0  # it cut
    assert not np.array_equal(sim.block_height_map(), p1)
    p2, b = run(11)
    np.testing.assert_array_equal(p1, p2)
    for sa, sb in zip(a, b, strict=True):
        for name in ("q", "dp", "ft_raw", "wrench_true_base", "tool_position", "sensor_rotation"):
            np.testing.assert_array_equal(getattr(sa, name), getattr(sb, name))
    _, c = run(12)
    assert not np.array_equal(a[-1].ft_raw, c[-1].ft_raw)


def test_step_returns_fresh_arrays_and_validates_actions(sim):
    s0 = sim.reset(0, "stiff", {"seconds": 10})
    s1 = sim.step(np.zeros(3))
    assert s1.q is not s0.q and not np.shares_memory(s1.qvel, sim.data.qvel)
    s1.q[:] = 99.0
    assert sim.step(np.zeros(3)).q[1] != 99.0
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros(2))
    big = sim.step(np.array([5.0, -5.0, 0.0]))
    np.testing.assert_array_equal(big.valve, [1.0, -1.0, 0.0])
    with pytest.raises(ValueError):
        sim.tool_velocity_to_valve(np.array([np.inf, 0.0]))
    for s in (s0, s1, big):
        assert s.q.shape == (6,) and s.dp.shape == (6,) and s.ft_raw.shape == (6,)
        assert s.sensor_rotation.shape == (3, 3) and s.wrench_true_base.shape == (6,)


def test_tool_velocity_mapping_moves_the_drum_as_commanded(sim):
    sim.reset(2, "soft", {"start": "above", "seconds": 30})
    for v in (np.array([-2e-3, 0.0]), np.array([0.0, 2e-3])):
        x0 = sim.tool_pose_planar()
        for _ in range(300):
            sim.step(sim.tool_velocity_to_valve(v))
        x1 = sim.tool_pose_planar()
        moved = np.array([x1[0] - x0[0], x1[1] - x0[1]])
        np.testing.assert_allclose(moved, v * 3.0, atol=0.6e-3)
        assert abs(x1[2]) < 5e-3  # pitch held


def test_contact_is_felt_by_ft_pressures_and_truth(sim):
    s = sim.reset(4, "stiff", {"seconds": 20})
    assert not s.contact and np.allclose(s.wrench_true_base, 0.0)
    dp0 = s.dp.copy()
    steps = [sim.step(sim.tool_velocity_to_valve(np.array([-0.45e-3, 0.0]))) for _ in range(900)]
    contact = np.array([x.contact for x in steps])
    assert contact[-300:].mean() > 0.6  # tooth kicks lift the drum off now and then
    truth = np.array([x.wrench_true_base for x in steps[-300:]])
    ft = np.array([x.sensor_rotation @ x.ft_raw[:3] for x in steps[-300:]])
    ft0 = s.sensor_rotation @ s.ft_raw[:3]
    assert truth[:, 0].mean() < -10.0  # sensor convention: reaction of the +x block resistance
    # the processed sensor reading follows the truth (same sign, similar mean)
    assert np.mean(ft[:, 0] - ft0[0]) == pytest.approx(truth[:, 0].mean(), rel=0.35)
    # the joint pressures carry the load
    dp = np.array([x.dp for x in steps[-300:]])
    assert np.abs(dp[:, 1:4].mean(0) - dp0[1:4]).max() > 0.05e6
    assert steps[-1].depth > 0.01 and steps[-1].removed_volume > 1e-7


def test_divergence_is_detected_and_never_returns_nan(sim):
    sim.reset(1, "soft", {"seconds": 10})
    sim.step(np.zeros(3))
    sim.data.qvel[2] = 1e3  # an absurd state
    s = sim.step(np.zeros(3))
    assert s.diverged
    for arr in (s.q, s.dp, s.ft_raw, s.wrench_true_base, s.tool_position):
        assert np.all(np.isfinite(arr))
    s2 = sim.step(np.zeros(3))
    assert s2.diverged and s2.t == s.t


def test_sensor_models():
    taps = fir_taps(20, 40.0, 1000.0)
    assert taps.sum() == pytest.approx(1.0)
    dec = Decimator(10, 2, 40.0, 1000.0)
    dec.fill([3.0, -1.0])
    np.testing.assert_allclose(dec.output(), [3.0, -1.0])
    # a 200 Hz component is strongly attenuated, 5 Hz passes
    t = np.arange(2000) * 1e-3
    for f, lo, hi in ((5.0, 0.95, 1.05), (200.0, 0.0, 0.05)):
        x = np.sin(2 * math.pi * f * t)
        y = np.convolve(x, taps[::-1], mode="valid")
        assert lo <= np.abs(y[100:]).max() <= hi


def test_config_validation():
    with pytest.raises(ValueError, match="unknown"):
        SimConfig.from_any({"bogus": 1})
    with pytest.raises(ValueError, match="multiple"):
        SimConfig.from_any({"physics_dt": 0.003})
    with pytest.raises(ValueError, match="session"):
        GrindingSimulator().reset(0, "medium")


def test_shipped_mjcf_asset_matches_the_generator():
    from fdn_env.arm_model import _ASSET_HEADER, build_mjcf, default_asset_path

    text = default_asset_path().read_text()
    assert text == _ASSET_HEADER + build_mjcf()
    m = mujoco.MjModel.from_xml_path(str(default_asset_path()))
    assert m.nq == 6 and m.nsensor == 2


def _quiet_sensors(**kw) -> SensorSuite:
    """A sensor suite without Δp offset/noise/quantisation error worth speaking of (LSB 1 µPa)."""
    prm = SensorParams(dp_offset_std=0.0, dp_noise_std=0.0, dp_lsb=1e-6, **kw)
    return SensorSuite(prm, np.random.default_rng(0))


def test_pressure_line_is_a_second_order_low_pass():
    hz, zeta, dt = 6.0, 0.6, 0.01
    s = _quiet_sensors(line_hz=(hz,) * 6, line_zeta=(zeta,) * 6)
    # steady state from the first reading: a constant chamber Δp is read unchanged
    for _ in range(5):
        np.testing.assert_allclose(s.pressures(np.full(6, 3.0e6), dt), 3.0e6, atol=1e-5)
    w0 = 2 * math.pi * hz
    for f, settle in ((1.0, 300), (6.0, 300), (15.0, 300)):
        s = _quiet_sensors(line_hz=(hz,) * 6, line_zeta=(zeta,) * 6)
        t = np.arange(settle + 400) * dt
        u = 1.0e5 * np.sin(2 * math.pi * f * t)
        y = np.array([s.pressures(np.full(6, ui), dt)[0] for ui in u])[settle:]
        ref = np.exp(-2j * math.pi * f * t[settle:])  # lock-in amplitude and phase at f
        gain_meas = 2 * abs((y * ref).mean()) / 1.0e5
        w = 2 * math.pi * f
        h = w0**2 / (w0**2 - w**2 + 2j * zeta * w0 * w) * np.sinc(f * dt)  # line x zero-order hold of the tick
        assert gain_meas == pytest.approx(abs(h), rel=0.03), (f, gain_meas, abs(h))
    assert abs(h) < 0.2  # 15 Hz chamber content is strongly attenuated at the transducer


def test_pressure_line_zero_hz_is_transparent_and_coefficients_are_checked():
    np.testing.assert_array_equal(line_coefficients((0.0,) * 2, (0.7,) * 2, 2, 0.01)[:, 4], 1.0)
    s = _quiet_sensors(line_hz=(0.0,) * 6)
    u = np.linspace(-1e6, 1e6, 6)
    np.testing.assert_allclose(s.pressures(u, 0.01), u, atol=1e-5)
    np.testing.assert_allclose(s.pressures(-u, 0.01), -u, atol=1e-5)
    with pytest.raises(ValueError, match="line_zeta"):
        line_coefficients((5.0,), (0.0,), 1, 0.01)


def test_session_pressure_chain_ranges_and_total_noise():
    for seed in range(6):
        sp = sample_session("soft" if seed % 2 else "stiff", np.random.default_rng(seed))
        p = sp.sensors
        assert len(p.line_hz) == 6 and all(4.0 <= x <= 10.0 for x in p.line_hz)
        assert all(0.5 <= z <= 0.9 for z in p.line_zeta)
        assert 0.0 <= p.ripple_pa <= 0.02 * sp.supply.ripple * sp.supply.pressure + 1e-9
        assert p.ripple_hz == sp.supply.ripple_hz
        suite = SensorSuite(p, np.random.default_rng(seed))
        assert 0.01e6 <= suite.dp_noise_rms() <= 0.021e6
        # measured broadband noise of a constant chamber Δp equals the documented total
        r = np.array([suite.pressures(np.full(6, 2.0e6), 0.01) for _ in range(4000)])
        assert r.std(0).mean() == pytest.approx(suite.dp_noise_rms(), rel=0.06)
    sp = sample_session("soft", np.random.default_rng(0), {"dp_line_hz": 0.0, "dp_ripple_frac": 0.0})
    assert sp.sensors.line_hz == (0.0,) * 6 and sp.sensors.ripple_pa == 0.0
