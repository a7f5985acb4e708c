"""Tests of the MuJoCo grinding simulator (fdn_env.sim, fdn_env.arm_model, fdn_env.sensors)."""

from __future__ import annotations

import importlib.util
import math
import pickle

import mujoco
import numpy as np
import pytest

from fdn_env import kernels as _k
from fdn_env.arm_model import ArmGeometry, build_model, planar_forward, planar_inverse, planar_jacobian
from fdn_env.sensors import Decimator, SensorSuite
from fdn_env.sessions import sample_session
from fdn_env.sim import DRUM_POSITIONS, GrindingSimulator, SimConfig

N_ARM = 6  # arm joints J1..J6; the tool mount's six joints follow in qpos/qvel
MOUNT = ("mount_x", "mount_y", "mount_z", "mount_rx", "mount_ry", "mount_rz")
SLOT = {"seconds": 10, "start": "slot"}


@pytest.fixture(scope="module")
def sim():
    return GrindingSimulator()


# ------------------------------------------------------------------------------------------------ model
def test_model_options_and_structure():
    m = build_model()
    assert m.opt.timestep == pytest.approx(0.001)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.njnt == m.nq == m.nv == 12 and m.nu == 3
    assert [m.joint(i).name for i in range(m.njnt)] == ["J1", "J2", "J3", "J4", "J5", "J6", *MOUNT]
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)  # no MuJoCo cutting contacts
    # joint ranges are in radians (compiler angle="radian")
    assert m.jnt_range[m.joint("J2").id][1] == pytest.approx(1.2)
    # a rigid mount (mount_hz = 0) leaves the six arm joints only
    assert build_model(ArmGeometry(mount_hz=0.0)).nq == N_ARM


def test_tool_mount_joints_have_the_documented_frequency_and_damping():
    """Each mount joint, alone, is a spring-damper on the grinder's own inertia about that joint (mass matrix):
    sqrt(k / M_ii) = 2π mount_hz (rot_hz for the hinges) and c / (2 sqrt(k M_ii)) = mount_zeta."""
    g = ArmGeometry(mount_hz=12.0, mount_rot_hz=8.0, mount_zeta=0.15)
    m = build_model(g)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    for name in MOUNT:
        j = m.joint(name).id
        dof = m.jnt_dofadr[j]
        k, c, inertia = m.jnt_stiffness[j], m.dof_damping[dof], full[dof, dof]
        hz = g.mount_hz if name in MOUNT[:3] else g.mount_rot_hz
        assert math.sqrt(k / inertia) / (2 * math.pi) == pytest.approx(hz, rel=1e-4), name
        assert c / (2 * math.sqrt(k * inertia)) == pytest.approx(g.mount_zeta, rel=1e-4), name


def test_mount_snubbers_hold_the_grinder_within_their_travel_under_push_down():
    """With ``mount_travel`` / ``mount_tilt`` the mount's joints are limited (a damped stop), so a full push-down into
    the stiff block that swings the unlimited mount by tens of mm stays within the travel (plus the soft stop's small
    give); with none set the model has no joint limit on the mount at all."""
    import gymnasium as gym

    import fdn_env  # noqa: F401  (registers the envs)

    free = build_model(ArmGeometry())
    assert not any(free.jnt_limited[free.joint(n).id] for n in MOUNT)
    peaks = []
    for geo in ({}, {"mount_travel": 0.003, "mount_tilt": 0.03}):
        env = gym.make("fdn_env/Grinding-v0", session="stiff", episode_seconds=3.0, sim_config={"geometry": geo})
        env.reset(seed=3)
        data = env.unwrapped.sim.data
        peak = np.zeros(6)
        while True:
            _, _, terminated, truncated, info = env.step(np.array([0.0, -1.0], dtype=np.float32))
            peak = np.maximum(peak, np.abs(data.qpos[N_ARM:N_ARM + 6]))
            assert not info["diverged"]
            if terminated or truncated:
                break
        env.close()
        peaks.append(peak)
    unlimited, limited = peaks
    assert unlimited[[0, 2]].max() > 0.010 and unlimited[4] > 0.1  # x / z slide and pitch rocking swing far
    assert np.all(limited[:3] <= 0.003 + 0.0015)
    assert limited[4] <= 0.03 + 0.015
    with pytest.raises(ValueError, match="mount_stop_s"):  # MuJoCo would clamp a stop faster than 2 steps
        SimConfig(physics_dt=0.004, control_dt=0.008, geometry=ArmGeometry(mount_travel=0.003, mount_stop_s=0.005))
    with pytest.raises(ValueError, match="mount_travel"):
        build_model(ArmGeometry(mount_travel=-0.001))


def test_planar_kinematics_match_mujoco():
    geom = ArmGeometry()
    m = build_model(geom)
    d = mujoco.MjData(m)
    q = (-0.9, 1.5, -0.55)
    d.qpos[1:4] = q  # tool mount undeflected (qpos[6:] = 0)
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
        d.qfrc_applied[:] = d.qfrc_bias - qf  # static (arm and mount joints): no acceleration
        mujoco.mj_forward(m, d)
        assert np.abs(d.qacc).max() < 1e-6
        rot = d.site_xmat[ft].reshape(3, 3)
        return rot @ d.sensordata[:3], rot @ d.sensordata[3:], p - d.site_xpos[ft]

    f0, m0, _ = hold_and_read(np.zeros(3))
    assert f0[2] > 100.0  # the tool weight hangs on the sensor
    force = np.array([120.0, 15.0, 40.0])
    f1, m1, r = hold_and_read(force)
    np.testing.assert_allclose(f1 - f0, -force, atol=1e-6)
    np.testing.assert_allclose(m1 - m0, -np.cross(r, force), atol=1e-6)


def test_shipped_mjcf_asset_matches_the_generator():
    from fdn_env.arm_model import _ASSET_HEADER, build_mjcf, default_asset_path

    text = default_asset_path().read_text()
    assert text == _ASSET_HEADER + build_mjcf()
    m = mujoco.MjModel.from_xml_path(str(default_asset_path()))
    assert m.nq == 12 and m.nsensor == 2


def test_config_validation():
    with pytest.raises(ValueError, match="unknown"):
        SimConfig.from_any({"bogus": 1})
    with pytest.raises(ValueError, match="multiple"):
        SimConfig.from_any({"physics_dt": 0.003})
    with pytest.raises(ValueError, match="drum_path must be one of"):
        SimConfig.from_any({"drum_path": "spline"})
    with pytest.raises(ValueError, match="session"):
        GrindingSimulator().reset(0, "medium")


# ------------------------------------------------------------------------------------------------ reset
def test_reset_settles_the_mount_at_its_static_deflection_with_the_drum_where_the_plan_says():
    """Before any hydraulic motion (no pre-roll) the reset state is a static balance: the mount's vertical spring
    carries the grinder's weight (k δ = m g), nothing moves, and the deflected drum sits where the slot plan puts it
    (just above the slot floor, not on it)."""
    sim0 = GrindingSimulator({"preroll_s": 0.0})
    m, d = sim0.model, sim0.data
    for seed in (0, 3):
        s = sim0.reset(seed, "soft", SLOT)
        sp = sim0.session_params
        z = m.joint("mount_z").id
        weight = m.body_mass[m.body("grinder").id] * -m.opt.gravity[2]
        assert abs(s.tool_pitch) < 1e-9  # tool vertical: the slide mount_z carries the whole weight
        assert -m.jnt_stiffness[z] * d.qpos[m.jnt_qposadr[z]] == pytest.approx(weight, rel=1e-3)
        assert np.all(d.qvel == 0.0)
        top = sim0.surface_height
        assert s.tool_position[0] == pytest.approx(sp.plan.x_start, abs=1e-5)
        depth = top - (s.tool_position[2] - sp.tool.radius)  # drum bottom below the block's original surface
        assert sp.plan.d_z - 0.5e-3 < depth < sp.plan.d_z
        assert 0.0 < _k.surface_clearance(sim0.grinding._gp, sim0.grinding.height, s.tool_position[0],
                                          s.tool_position[2]) < 1e-3
        assert not s.contact
        # and it stays put: a mount released undeflected would fall ~g t² / 2 (0.5 mm in 10 ms), ~0.1 m/s
        for _ in range(2):
            x = sim0.step(sim0.tool_velocity_to_valve(np.zeros(2)))
        assert np.abs(d.qvel[N_ARM:]).max() < 5e-3
        assert abs(x.tool_position[2] - s.tool_position[2]) < 50e-6


@pytest.mark.parametrize("seed", [1, 6])
def test_slot_start_does_not_drop_the_drum_during_preroll_or_the_static_phase(sim, seed):
    """With the default pre-roll, the slot is not cut before t = 0 (the height map equals the one of a reset without
    pre-roll), the mount has settled, and holding still through the static phase never touches the block."""
    sim0 = GrindingSimulator({"preroll_s": 0.0})
    s0 = sim0.reset(seed, "stiff", SLOT)
    s = sim.reset(seed, "stiff", SLOT)
    np.testing.assert_array_equal(sim.block_height_map(), sim0.block_height_map())
    assert np.abs(sim.data.qvel[N_ARM:]).max() < 5e-3  # mount at rest (m/s, rad/s; what is left is the arm's creep)
    # an unsettled mount would put the drum g / ω² ≈ 2.5 mm low; the arm's hold loop may creep by ~1 mm
    assert s.tool_position[2] > s0.tool_position[2] - 0.1e-3
    np.testing.assert_allclose(s.tool_position, s0.tool_position, atol=1.5e-3)
    n_static = int(round(sim.session_params.plan.static_s / sim.dt))
    assert n_static >= 100
    for _ in range(n_static):
        x = sim.step(sim.tool_velocity_to_valve(np.zeros(2)))
        assert not x.contact and x.removed_volume == 0.0
        assert np.all(x.wrench_true_base == 0.0)
        assert x.tool_position[2] > s0.tool_position[2] - 0.1e-3


def test_reset_is_deterministic_restores_the_block_and_a_pickled_copy_continues_identically(sim):
    v = np.array([-1.5e-3, 0.0])
    fields = ("q", "qvel", "dp", "ft_raw", "wrench_true_base", "tool_position", "sensor_rotation", "valve")

    def run(seed, n=400, copy_at=None):
        s = sim.reset(seed, "soft", {"seconds": 10})
        pristine = sim.block_height_map()
        out, clone = [s], None
        for k in range(n):
            if k == copy_at:
                clone = pickle.loads(pickle.dumps(sim))
            out.append(sim.step(sim.tool_velocity_to_valve(v)))
        return pristine, out, clone

    p1, a, clone = run(11, copy_at=200)
    assert a[-1].removed_volume > 0  # it cut
    assert not np.array_equal(sim.block_height_map(), p1)
    p2, b, _ = run(11)
    np.testing.assert_array_equal(p1, p2)

    def same(sa, sb):
        for name in fields:
            np.testing.assert_array_equal(getattr(sa, name), getattr(sb, name))
        assert (sa.t, sa.contact, sa.removed_volume, sa.depth) == (sb.t, sb.contact, sb.removed_volume, sb.depth)

    for sa, sb in zip(a, b, strict=True):
        same(sa, sb)
    # the copy taken mid-cut (mount, hydraulics, decimator, sensor random stream) continues the episode bitwise
    assert any(x.contact for x in a[150:201])
    for k in range(200, 400):
        same(clone.step(clone.tool_velocity_to_valve(v)), a[k + 1])
    _, c, _ = run(12)
    assert not np.array_equal(a[-1].ft_raw, c[-1].ft_raw)


# ------------------------------------------------------------------------------------------------ stepping
def test_step_returns_fresh_arrays_of_the_documented_shapes_and_validates_actions(sim):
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
        for name in ("q", "qvel", "dp", "ft_raw", "wrench_true_base"):
            assert getattr(s, name).shape == (6,) and getattr(s, name).dtype == np.float64, name
        assert s.sensor_rotation.shape == (3, 3) and s.sensor_position.shape == (3,)
        assert s.tool_position.shape == (3,) and s.valve.shape == (3,)
    # q / qvel are the arm's joints (not the mount's): encoder readings of J1..J6, their true rates
    np.testing.assert_allclose(big.q - sim.sensors.encoder_offset, sim.data.qpos[:N_ARM], atol=sim.sensors.encoder_res)
    np.testing.assert_array_equal(big.qvel, sim.data.qvel[:N_ARM])
    assert big.tool_pitch == pytest.approx(sim.data.qpos[1:4].sum())
    # the drum centre at the final joint state (the default drum_position="current"), not MuJoCo's site_xpos as
    # read after mj_step, which is the pose the last step integrated from
    kin = mujoco.MjData(sim.model)
    kin.qpos[:] = sim.data.qpos
    mujoco.mj_kinematics(sim.model, kin)
    np.testing.assert_allclose(big.tool_position, kin.site("drum_center").xpos, rtol=0, atol=3e-6)


def test_tool_velocity_mapping_moves_the_drum_as_commanded(sim):
    sim.reset(2, "soft", {"start": "above", "seconds": 30})
    for v in (np.array([-2e-3, 0.0]), np.array([0.0, 2e-3])):
        x0 = sim.tool_pose_planar()
        p0 = sim.data.site("drum_center").xpos.copy()
        for _ in range(300):
            sim.step(sim.tool_velocity_to_valve(v))
        x1 = sim.tool_pose_planar()
        moved = np.array([x1[0] - x0[0], x1[1] - x0[1]])
        # the real (mount-deflected) drum follows the rigid kinematics of the joints at constant speed
        p1 = sim.data.site("drum_center").xpos
        np.testing.assert_allclose(p1[[0, 2]] - p0[[0, 2]], moved, atol=0.2e-3)
        # within the servo's precision: the dead-band inverse blends in over SimConfig.deadband_blend of joint error
        # (the dead zone a dead-band valve servo keeps); three joints' zones add up over their lever arms at the drum
        g = sim.geometry
        precision = sim.config.deadband_blend * (g.upper_arm + g.forearm + g.tool_length)
        np.testing.assert_allclose(moved, v * 3.0, atol=precision)
        assert abs(x1[2]) < 5e-3  # pitch held


def test_contact_is_felt_by_ft_pressures_and_truth(sim):
    s = sim.reset(4, "stiff", {"seconds": 20})
    assert not s.contact and np.allclose(s.wrench_true_base, 0.0)
    dp0 = s.dp.copy()
    steps = [sim.step(sim.tool_velocity_to_valve(np.array([-0.45e-3, 0.0]))) for _ in range(900)]
    contact = np.array([x.contact for x in steps])
    assert contact[-300:].mean() > 0.6  # pick kicks lift the drum off now and then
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


def test_divergence_is_detected_and_never_returns_nan(sim, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its instability warning to ./MUJOCO_LOG.TXT
    sim.reset(1, "soft", {"seconds": 10})
    sim.step(np.zeros(3))
    sim.data.qvel[2] = 1e3  # an absurd state
    s = sim.step(np.zeros(3))
    assert s.diverged
    for arr in (s.q, s.dp, s.ft_raw, s.wrench_true_base, s.tool_position):
        assert np.all(np.isfinite(arr))
    s2 = sim.step(np.zeros(3))
    assert s2.diverged and s2.t == s.t


# ------------------------------------------------------------------------------------------------ sensors
def _logger(ss: np.ndarray, n_sub: int, ft_x: np.ndarray, chamber_dp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run physics-rate signals through the simulator's per-step sensor path (:func:`kernels.substep_post`, with
    the simulator's ``ss``): ``ft_x`` (n,) into the F/T x channel, ``chamber_dp`` (n,) as J2's chamber Δp; returns
    what the logger samples once per tick: (F/T x (n // n_sub,), J2 transducer Δp (n // n_sub,))."""
    dec = Decimator(18, 1.0 / ss[_k.SS_H])
    ss = ss.copy()
    hs, gs = np.zeros((3, _k.HS_N)), np.zeros(_k.GS_N)
    sensordata, act, xdp, out = np.zeros(6), np.zeros(3), np.zeros(3), np.zeros(_k.OUT_N)
    ft, dp = [], []
    for i in range(ft_x.shape[0]):
        sensordata[0] = ft_x[i]
        hs[0, _k.HS_PA] = chamber_dp[i]
        _k.substep_post(i % n_sub, n_sub, ss, hs, gs, sensordata, act, dec.sos, dec.state, xdp, out)
        if (i + 1) % n_sub == 0:
            ft.append(out[_k.OUT_Y])
            dp.append(out[_k.OUT_Y + 6])
    return np.array(ft), np.array(dp)


def _phasor(y: np.ndarray, f: float, dt: float) -> complex:
    """Least-squares complex amplitude of the sinusoid at ``f`` [Hz] in samples ``y`` spaced ``dt`` [s]."""
    t = np.arange(y.shape[0]) * dt
    basis = np.stack([np.cos(2 * math.pi * f * t), np.sin(2 * math.pi * f * t), np.ones_like(t)], axis=1)
    c, s, _ = np.linalg.lstsq(basis, y, rcond=None)[0]
    return complex(c, -s)


@pytest.mark.parametrize("physics_dt", [0.001, 0.0005])
def test_decimator_is_alias_free_above_50hz_and_flat_at_5hz(physics_dt):
    """Tones injected at the physics rate and sampled at 100 Hz: 60 / 90 Hz (and supply-ripple 210 Hz) alias to
    40 / 10 / 10 Hz at ≤ −40 dB; 5 Hz passes within 1 dB. The response is in Hz, so a finer physics step keeps it."""
    cfg = SimConfig.from_any({"physics_dt": physics_dt})
    ss = np.zeros(_k.SS_N)
    ss[_k.SS_H] = cfg.physics_dt
    n_sub = int(round(cfg.control_dt / cfg.physics_dt))
    t = np.arange(int(round(3.0 / physics_dt))) * physics_dt
    skip = 50  # 0.5 s of filter start-up
    for f, lo_db, hi_db in ((5.0, -1.0, 1.0), (60.0, -np.inf, -40.0), (90.0, -np.inf, -40.0),
                            (210.0, -np.inf, -40.0)):
        tone = np.sin(2 * math.pi * f * t)
        ft, _ = _logger(ss, n_sub, tone, np.zeros_like(t))
        alias = abs(f - 100.0 * round(f / 100.0))
        gain_db = 20 * math.log10(abs(_phasor(ft[skip:], alias, cfg.control_dt)))
        assert lo_db <= gain_db <= hi_db, (f, gain_db)
        if hi_db < 0:
            assert np.abs(ft[skip:]).max() < 0.01  # nothing of the tone survives, at any frequency
    dec = Decimator(3, 1.0 / physics_dt)
    dec.settle(np.array([3.0, -1.0, 0.0]))  # a settled logger passes a constant unchanged
    out = np.array([_k._sos_step(dec.sos, dec.state, c, v) for c, v in enumerate((3.0, -1.0, 0.0))])
    np.testing.assert_allclose(out, [3.0, -1.0, 0.0], atol=1e-9)


def test_dp_readings_follow_the_chamber_dp_with_the_transducer_bandwidth(sim):
    """J2's chamber Δp and the F/T channel get the same tone: their ratio at the logger is the joint-mounted
    transducer alone — the gain and delay of a first-order 200–500 Hz transducer through the pass band (≤ 0.15 dB,
    τ = 1 / (2π f_b) < 1 ms), not the attenuation and tens of ms of a 4–10 Hz hydraulic line."""
    for seed in (0, 7):
        sim.reset(seed, "soft", SLOT)
        fb = sim.session_params.sensors.dp_bandwidth_hz
        assert 200.0 <= fb <= 500.0
        ss = sim._ss.copy()
        h = ss[_k.SS_H]
        t = np.arange(3000) * h
        for f in (5.0, 20.0, 35.0):
            tone = 1.0e5 * np.sin(2 * math.pi * f * t)
            ft, dp = _logger(ss, sim.n_sub, tone, 2.0e6 + tone)
            ratio = _phasor(dp[50:], f, sim.dt) / _phasor(ft[50:], f, sim.dt)
            first_order = 1.0 / (1.0 + 1j * f / fb)
            assert 20 * math.log10(abs(ratio) / abs(first_order)) == pytest.approx(0.0, abs=0.03), (f, ratio)
            delay = -np.angle(ratio) / (2 * math.pi * f)
            assert abs(delay - 1.0 / (2 * math.pi * fb)) < 0.5 * h, (seed, f, delay)  # within half a physics step
        # a constant chamber Δp is read unchanged (DC gain 1 through transducer and decimator)
        _, dp = _logger(ss, sim.n_sub, np.zeros(2000), np.full(2000, 2.0e6))
        assert dp[-1] == pytest.approx(2.0e6, rel=1e-6)


def test_dp_readings_are_the_chamber_dp_plus_the_transducer_offset_and_noise(sim):
    """In the running simulator, holding still: J2–J4 readings minus the actuators' chamber Δp average to the
    episode's transducer offset, with the session's white + quantisation noise."""
    sim.reset(5, "soft", SLOT)
    err = []
    for _ in range(400):
        s = sim.step(sim.tool_velocity_to_valve(np.zeros(2)))
        err.append(s.dp[1:4] - np.array([a.delta_p for a in sim.actuators]))
    err = np.array(err)
    noise = sim.sensors.dp_noise_rms()
    np.testing.assert_allclose(err.mean(0), sim.sensors.dp_offset[1:4], atol=4 * noise / math.sqrt(len(err)) + 2e3)
    np.testing.assert_allclose(err.std(0), noise, rtol=0.15)


def test_session_dp_transducer_ranges_and_total_noise():
    for seed in range(6):
        sp = sample_session("soft" if seed % 2 else "stiff", np.random.default_rng(seed))
        p = sp.sensors
        assert 200.0 <= p.dp_bandwidth_hz <= 500.0
        suite = SensorSuite(p, np.random.default_rng(seed))
        assert 0.01e6 <= suite.dp_noise_rms() <= 0.021e6
        # measured broadband noise of a constant chamber Δp equals the documented total
        q, w = np.zeros(6), np.zeros(6)
        r = np.array([suite.read(q, np.full(6, 2.0e6), w, 0.01)[1] for _ in range(4000)])
        assert r.std(0).mean() == pytest.approx(suite.dp_noise_rms(), rel=0.06)
        np.testing.assert_allclose(r.mean(0) - 2.0e6, suite.dp_offset, atol=4 * suite.dp_noise_rms() / math.sqrt(4000))


def test_the_drum_path_option_reaches_the_cut_and_survives_pickling():
    """``SimConfig(drum_path="linear")`` changes the cutting quadrature of a running simulator (not the default's
    outputs), keeps the cut physical, and a pickled copy carries it on bit for bit."""
    runs = {}
    for path in ("hold", "linear"):
        sim = GrindingSimulator({"drum_path": path})
        sim.reset(3, "stiff", {"start": "slot"})
        feed = np.array([-5e-3, -1e-3])  # into the slot's end wall, m/s
        steps = [sim.step(sim.tool_velocity_to_valve(feed)) for _ in range(150)]
        copy = pickle.loads(pickle.dumps(sim))
        a, b = sim.step(sim.tool_velocity_to_valve(feed)), copy.step(copy.tool_velocity_to_valve(feed))
        np.testing.assert_array_equal(a.wrench_true_base, b.wrench_true_base)
        runs[path] = np.array([s.wrench_true_base for s in steps])
        assert sim.grinding.drum_path == copy.grinding.drum_path == path
    assert np.all(np.isfinite(runs["linear"])) and np.abs(runs["linear"][:, :3]).max() < 2000.0
    assert np.linalg.norm(runs["linear"][:, :3], axis=1).max() > 20.0  # it cuts
    assert not np.array_equal(runs["hold"], runs["linear"])


def test_a_last_digit_change_of_the_physics_step_is_another_realisation_of_the_same_cut():
    """The step-convergence benchmark's realisations run at ``h·(1 + r·2e-12)``. The simulator accepts that step; the
    run starts out as the plain one (within 1e-6 of the force over the first 0.3 s: the step change does nothing
    physical) and then departs from it (the cutting contact is chaotic, its differences grow ~10× per 0.1 s), so
    by 2 s it is another realisation and the benchmark's realisation spread measures the statistics' scatter."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "benchmarks" / "bench_step_convergence.py"
    spec = importlib.util.spec_from_file_location("bench_step_convergence", script)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    runs = []
    for r in (0, 1):
        sim = GrindingSimulator({"physics_dt": 1e-3 * (1.0 + r * bench.REALISATION_EPS)})
        sim.reset(3, "stiff", {"start": "slot"})
        feed = np.array([-5e-3, -1e-3])  # into the slot's end wall, m/s
        runs.append(np.array([sim.step(sim.tool_velocity_to_valve(feed)).wrench_true_base for _ in range(200)]))
    f = np.linalg.norm(runs[0][:, :3], axis=1)
    diff = np.abs(runs[1] - runs[0])[:, :3].max(axis=1)
    assert f[:30].max() > 10.0 and f.max() > 50.0  # it cuts from 0.15 s on
    assert diff[:30].max() < 1e-6 * f.max()
    assert diff[150:].max() > 0.01 * f.max()
    bad = subprocess.run([sys.executable, str(script), "--realisations", "9"], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode != 0 and "--realisations must be 1–8" in bad.stderr


def test_the_current_drum_position_is_the_pose_mujoco_steps_from():
    """``mj_step`` runs its forward pass before it integrates, so ``site_xpos`` read after it is the pose of the
    step before. With ``drum_position="current"`` each physics step cuts from its own drum centre: after a tick the
    kernel's last centre equals the pose MuJoCo stepped from (within 1 µm while the drum vibrates in the cut), and
    the recorded ``tool_position`` is the kinematics of the final joint state (within 3 µm); with ``"previous"`` both
    trail that pose by one step's travel, h·v."""
    lags, tool_lags = {}, {}
    for position in DRUM_POSITIONS:
        sim = GrindingSimulator({"drum_position": position})
        sim.reset(3, "stiff", {"start": "slot"})
        feed = np.array([-5e-3, -1e-3])  # into the slot's end wall, m/s
        gs, sid, h = sim.grinding._gs, sim._drum_sid, sim.config.physics_dt
        lag, travel, tool_lag = [], [], []
        kin = mujoco.MjData(sim.model)
        for _ in range(150):
            step = sim.step(sim.tool_velocity_to_valve(feed))
            site = sim.data.site_xpos[sid]
            lag.append(np.hypot(site[0] - gs[_k.GS_POSE_X], site[2] - gs[_k.GS_POSE_Z]))
            travel.append(h * np.hypot(gs[_k.GS_VX], gs[_k.GS_VZ]))
            kin.qpos[:] = sim.data.qpos
            mujoco.mj_kinematics(sim.model, kin)
            tool_lag.append(np.linalg.norm(step.tool_position - kin.site_xpos[sid]))
        assert np.linalg.norm(step.wrench_true_base[:3]) > 10.0  # it cuts
        lags[position] = (np.array(lag), np.array(travel))
        tool_lags[position] = np.array(tool_lag)
        copy = pickle.loads(pickle.dumps(sim))  # the option and the Jacobian the kernel reads travel with a copy
        a, b = sim.step(sim.tool_velocity_to_valve(feed)), copy.step(copy.tool_velocity_to_valve(feed))
        np.testing.assert_array_equal(a.wrench_true_base, b.wrench_true_base)
    lag, travel = lags["current"]
    assert lag.max() < 1e-6 < travel.max()
    lag_prev, travel = lags["previous"]
    moving = travel > 1e-6
    assert moving.sum() > 20
    assert np.median(lag_prev[moving]) > 10.0 * lag.max()
    assert 0.5 < np.median(lag_prev[moving]) / np.median(travel[moving]) < 2.0  # one step of travel
    assert tool_lags["current"].max() < 3e-6  # first order in h: the Jacobian is the tick start's
    assert np.median(tool_lags["previous"][moving]) > 10.0 * tool_lags["current"].max()
    with pytest.raises(ValueError, match="drum_position"):
        SimConfig(drum_position="next")


@pytest.mark.parametrize("seed", [1, 2])
def test_the_stiff_cut_converges_in_the_physics_step_from_the_current_drum_pose(seed):
    """A short case of the step-convergence benchmark (15 s stiff slot episodes, h = 1 and 0.25 ms): from the step's
    own drum pose the mean contact force agrees within 10 %; from the previous step's pose (the one-step delay
    ``drum_position="previous"`` keeps for the figures measured on it) the 1 ms cut is over 12 % too strong."""
    from fdn_env.dataset import simulate_episode

    def mean_force(position, h):
        ep = simulate_episode(seed, "stiff", seconds=15.0, config={"physics_dt": h, "drum_position": position})
        f = np.linalg.norm(ep.extras["wrench_true_base"][:, :3], axis=1)
        contact = ep.extras["contact"]
        assert contact.mean() > 0.3  # the slot start cuts from the first seconds
        return f[contact].mean()

    current = mean_force("current", 2.5e-4) / mean_force("current", 1e-3)
    previous = mean_force("previous", 2.5e-4) / mean_force("previous", 1e-3)
    assert abs(current - 1.0) < 0.1
    assert previous < 0.88
