"""Tests of the MuJoCo grinding simulator (fdn_env.sim, fdn_env.arm_model, fdn_env.sensors)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from fdn_env.arm_model import ArmGeometry, build_model, planar_forward, planar_inverse, planar_jacobian
from fdn_env.sensors import Decimator, fir_taps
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
