"""Compiled kernels (fdn_env.kernels) and the simulator plumbing around them: behaviour, limits and invariances.

The kernels are the one implementation of the physics, so nothing here replays a transcription of them: the tick
is checked against its own Python-loop fallback and across processes (determinism), the sensor chain against
scipy's filters (the readable oracle of a biquad cascade) and against its specification (band edges, bandwidth,
noise levels), the valve mapping by what it must achieve (a continuous dead-band inverse, the requested tool
velocity), and the drum motor's random events by their step-size independence. SI units throughout.
"""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import lfilter, sosfilt, sosfreqz

from fdn_env import kernels as K
from fdn_env.grinding import GrindingModel, MaterialParams, ToolParams
from fdn_env.hydraulics import HydraulicActuator, default_actuator_params, pack_actuators, unpack_actuators
from fdn_env.sensors import Decimator, SensorParams, SensorSuite, decimation_filter
from fdn_env.sim import GrindingSimulator

#: episode overrides that put the block out of the drum's reach (free-air motion)
FREE_AIR = {"start": "above", "seconds": 20, "supply_ripple": 0.0, "block_offset_x": -0.6, "block_offset_z": -0.1}


@pytest.fixture(scope="module")
def sim() -> GrindingSimulator:
    """One simulator for the tests of this module (each test resets it)."""
    return GrindingSimulator()


# ---------------------------------------------------------------------------------------------- tick plumbing
def _trajectory(sim, seed, n):
    s = sim.reset(seed, "stiff", {"start": "slot", "seconds": 20})
    rows = [s.ft_raw]
    for _ in range(n):
        s = sim.step(sim.tool_velocity_to_valve(np.array([-1.5e-3, 0.0])))
        rows.append(np.concatenate([s.q, s.dp, s.ft_raw, s.wrench_true_base, s.qvel, [s.removed_volume]]))
    return np.array(rows[1:]), sim.block_height_map()


def test_compiled_tick_equals_the_python_loop_fallback():
    fast = GrindingSimulator()
    assert fast._mj_fn != 0  # the C entry point of mj_step is found on this platform
    slow = GrindingSimulator()
    slow._mj_fn = 0
    a, ha = _trajectory(fast, 4, 400)
    b, hb = _trajectory(slow, 4, 400)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ha, hb)
    assert a[-1, -1] > 0.0  # it cut


_CHILD = """
import hashlib, numpy as np
from fdn_env.sim import GrindingSimulator
sim = GrindingSimulator()
s = sim.reset(7, "soft", {"start": "slot", "seconds": 20})
h = hashlib.sha256()
for _ in range(200):
    s = sim.step(sim.tool_velocity_to_valve(np.array([-1.5e-3, 0.0])))
    for a in (s.q, s.dp, s.ft_raw, s.wrench_true_base, s.qvel):
        h.update(a.tobytes())
print(h.hexdigest())
"""


def test_same_seed_is_bitwise_identical_across_processes():
    """A fresh process gives the bit pattern this (already warm) process gives for the same seed."""
    child = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, check=True).stdout.strip()
    here = GrindingSimulator()
    here.reset(7, "soft", {"start": "slot", "seconds": 20})
    h = hashlib.sha256()
    for _ in range(200):
        s = here.step(here.tool_velocity_to_valve(np.array([-1.5e-3, 0.0])))
        for a in (s.q, s.dp, s.ft_raw, s.wrench_true_base, s.qvel):
            h.update(a.tobytes())
    assert len(child) == 64 and child == h.hexdigest()


def test_packed_actuator_state_round_trips():
    """pack_actuators stacks J2–J4 rows in order (copies); stepping a packed row and unpacking updates exactly that
    actuator's state, as stepping the actuator object itself does."""
    acts = [HydraulicActuator(p) for p in default_actuator_params()]
    twins = [HydraulicActuator(p) for p in default_actuator_params()]
    qs = (-0.9, 1.5, -0.6)
    for a, t, q in zip(acts, twins, qs, strict=True):
        a.set_equilibrium(q, 300.0, 5e6)
        t.set_equilibrium(q, 300.0, 5e6)
    hp, hs = pack_actuators(acts)
    assert hp.shape == (3, K.HP_N) and hs.shape == (3, K.HS_N)
    for j, a in enumerate(acts):
        np.testing.assert_array_equal(hp[j], a.row)
        np.testing.assert_array_equal(hs[j], a.state)
    before = [a.state.copy() for a in acts]
    for _ in range(50):
        for j, (t, q) in enumerate(zip(twins, qs, strict=True)):
            K.hydraulic_step(hp[j], hs[j], 0.5, q, 0.01, 18e6, 1e-3)
            t.step(0.5, q, 0.01, 18e6, 1e-3)
    for a, b in zip(acts, before, strict=True):
        np.testing.assert_array_equal(a.state, b)  # packing copied: the objects did not move yet
    unpack_actuators(hs, acts)
    for a, t in zip(acts, twins, strict=True):
        np.testing.assert_array_equal(a.state, t.state)
        assert a.pressure_a != 5e6  # it did move


def test_simulator_actuators_carry_the_ticked_state(sim):
    """After a tick the simulator's actuator objects hold the packed state the kernel advanced."""
    sim.reset(2, "soft", FREE_AIR)
    for _ in range(20):
        sim.step(np.array([0.3, -0.2, 0.1]))
    for j, a in enumerate(sim.actuators):
        np.testing.assert_array_equal(a.state, sim._hs[j])


# ---------------------------------------------------------------------------------------------- sensor chain
@pytest.mark.parametrize("physics_hz", [1000.0, 2000.0, 10000.0])
def test_decimation_filter_attenuates_above_50hz_and_is_flat_below_30hz(physics_hz):
    """The logger's anti-alias IIR: ≥ 40 dB of attenuation from 50 Hz (the 100 Hz logger's Nyquist frequency) to the
    physics Nyquist, < 1 dB ripple below 30 Hz and unit gain at DC (the static calibration of every logged channel),
    whatever the physics rate."""
    sos = decimation_filter(physics_hz)
    f = np.concatenate([[0.0], np.linspace(0.1, 30.0, 300), np.linspace(50.0, 0.5 * physics_hz, 4000)])
    _, resp = sosfreqz(sos, worN=f, fs=physics_hz)
    db = 20.0 * np.log10(np.maximum(np.abs(resp), 1e-300))
    assert abs(db[0]) < 1e-6
    passband = db[f <= 30.0]
    assert passband.max() - passband.min() < 1.0 and passband.max() < 1e-6
    assert db[f >= 50.0].max() <= -40.0
    with pytest.raises(ValueError, match="Nyquist"):
        decimation_filter(80.0)


def _substep_post_run(sim, sensordata, dp_true, xdp0=None, zf=None):
    """Run the tick's post-step sensor kernel over ``len(sensordata)`` physics steps of ``sim`` (copies of its packed
    state): F/T channel 0 gets ``sensordata[k]``, J2's chamber Δp is ``dp_true[k]``. Returns (filtered F/T channel 0,
    J2 transducer output, filtered J2 Δp) per step."""
    ss = sim._ss.copy()
    hs = sim._hs.copy()
    gs = sim.grinding._gs.copy()
    sos = sim.decimator.sos
    zf = np.zeros_like(sim.decimator.state) if zf is None else zf
    xdp = np.zeros(3) if xdp0 is None else xdp0
    sd = np.zeros(sim.data.sensordata.shape[0])
    act_force = np.zeros(sim.data.actuator_force.shape[0])
    out = np.zeros(K.OUT_N)
    rows = []
    for k, (x, dp) in enumerate(zip(sensordata, dp_true, strict=True)):
        sd[0] = x
        hs[0, K.HS_PA], hs[0, K.HS_PB] = dp, 0.0
        K.substep_post(k, sim.n_sub, ss, hs, gs, sd, act_force, sos, zf, xdp, out)
        rows.append((out[K.OUT_Y], xdp[0], out[K.OUT_Y + 6]))
    return np.array(rows)


def test_tick_sensor_chain_equals_scipy_filters(sim):
    """The tick's 1 kHz sensor chain is a biquad cascade (= scipy.signal.sosfilt) and, for Δp, a first-order lag in
    front of it (= scipy.signal.lfilter of the same lag)."""
    sim.reset(1, "soft", FREE_AIR)
    rng = np.random.default_rng(3)
    n = 600
    x = rng.normal(size=n) * 100.0
    dp = 5e6 + np.cumsum(rng.normal(size=n)) * 1e4
    got = _substep_post_run(sim, x, dp)
    sos = sim.decimator.sos
    np.testing.assert_allclose(got[:, 0], sosfilt(sos, x), rtol=1e-10, atol=1e-10)
    alpha = sim._ss[K.SS_DP_ALPHA]
    lag = lfilter([alpha], [1.0, alpha - 1.0], dp)
    np.testing.assert_allclose(got[:, 1], lag, rtol=1e-12)
    np.testing.assert_allclose(got[:, 2], sosfilt(sos, lag), rtol=1e-10)


def test_settled_decimator_holds_a_constant_input(sim):
    """Decimator.settle puts the filter in its DC steady state: a constant input then comes out unchanged."""
    sim.reset(1, "soft", FREE_AIR)
    dec = Decimator(18, 1.0 / sim.config.physics_dt)
    values = np.linspace(-300.0, 7e6, 18)
    dec.settle(values)
    got = _substep_post_run(sim, np.full(200, values[0]), np.full(200, values[6]), xdp0=np.full(3, values[6]),
                            zf=dec.state)
    np.testing.assert_allclose(got[:, 0], values[0], rtol=1e-9)
    np.testing.assert_allclose(got[:, 2], values[6], rtol=1e-9)


@pytest.mark.parametrize("physics_dt", [1e-3, 1e-4])
def test_dp_transducer_is_a_first_order_lag_with_the_configured_bandwidth(physics_dt):
    """The joint-mounted Δp transducer answers a chamber Δp step as 1 − exp(−t/τ), τ = 1/(2π f_bw) with f_bw the
    episode's SensorParams.dp_bandwidth_hz (63 % at τ), sampled exactly whatever the physics step."""
    s = GrindingSimulator({"physics_dt": physics_dt})
    s.reset(4, "soft", FREE_AIR)
    f_bw = s.session_params.sensors.dp_bandwidth_hz
    assert 200.0 <= f_bw <= 500.0
    tau = 1.0 / (2.0 * math.pi * f_bw)
    n = int(round(5 * tau / physics_dt)) + 1
    got = _substep_post_run(s, np.zeros(n), np.full(n, 1e6))[:, 1] / 1e6
    t = physics_dt * np.arange(1, n + 1)
    np.testing.assert_allclose(got, -np.expm1(-t / tau), rtol=1e-9, atol=1e-12)
    if physics_dt < 0.2 * tau:
        assert np.interp(tau, t, got) == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)


def _readings(seed: int, n: int = 250, block: int | None = None, params: SensorParams | None = None):
    suite = SensorSuite(params or SensorParams(), np.random.default_rng(seed))
    if block is not None:
        suite._BLOCK = block
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(n):  # 250 ticks of 18 normals cross the 1800-normal pre-draw block twice
        q, dp, ft = rng.normal(size=6), rng.normal(size=6) * 1e6, rng.normal(size=6) * 50
        rows.append(np.concatenate(suite.read(q, dp, ft, 0.01)))
    return np.array(rows), suite


def test_sensor_readings_are_deterministic_per_seed():
    """Same seed → bitwise the same readings (whatever the size of the pre-drawn noise block); another seed → other
    readings."""
    a, _ = _readings(9)
    b, _ = _readings(9)
    c, _ = _readings(9, block=7)
    d, _ = _readings(10)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert np.mean(a[:, 6:] != d[:, 6:]) > 0.9  # Δp and F/T (quantised Δp may coincide now and then)


def test_sensor_imperfections_have_the_configured_statistics():
    """Encoders: quantised to 2π/counts around q + offset. Δp: multiples of the logger LSB with mean true + offset
    and rms the white + quantisation noise. F/T (noise off): bias + a random walk of the configured increments."""
    p = SensorParams()
    suite = SensorSuite(replace(p, ft_noise_frac=0.0), np.random.default_rng(5))
    n, dt = 3000, 0.01
    q_true = np.array([0.1, -0.9, 1.5, -0.6, 0.2, -0.3])
    dp_true = np.full(6, 5.3e6)
    ft_true = np.array([10.0, -20.0, 300.0, 1.0, -2.0, 3.0])
    reads = [suite.read(q_true, dp_true, ft_true, dt) for _ in range(n)]
    q = np.array([r[0] for r in reads])
    dp = np.array([r[1] for r in reads])
    ft = np.array([r[2] for r in reads])
    res = 2.0 * math.pi / p.counts_per_rev
    assert np.all(np.abs(q - (q_true + suite.encoder_offset)) <= 0.5 * res * (1 + 1e-9))
    np.testing.assert_allclose(dp / p.dp_lsb, np.round(dp / p.dp_lsb), atol=1e-6)
    rms = suite.dp_noise_rms()
    np.testing.assert_allclose(dp.mean(0), dp_true + suite.dp_offset, atol=5.0 * rms / math.sqrt(n))
    np.testing.assert_allclose(dp.std(0), rms, rtol=0.06)
    drift = ft - ft_true - suite.ft_bias
    steps = np.diff(drift, axis=0) / suite.ft_fs
    np.testing.assert_allclose(steps.std(0), p.ft_drift_frac_per_sqrt_s * math.sqrt(dt), rtol=0.06)
    assert np.all(np.abs(suite.ft_bias) <= p.ft_bias_frac * suite.ft_fs)


# ---------------------------------------------------------------------------------------------- valve mapping
def _valve_at_error(sim, err: np.ndarray) -> np.ndarray:
    """Valve commands (3,) for zero tool velocity with the joint reference ``err`` [rad] away from the joints."""
    sim._ik_active = True
    sim._qref[:] = sim.data.qpos[1:4] + err
    return sim.tool_velocity_to_valve(np.zeros(2))


def test_dead_band_inverse_is_continuous_in_the_joint_error_and_zero_at_zero_error(sim):
    """The valve command is zero on the reference, odd, monotone and Lipschitz in the joint error (no ± dead-band
    jump at zero error: SimConfig.deadband_blend), and past the blend band the opening it leaves after the valve's
    dead band is the linear P demand, position_gain · error / valve gain."""
    sim.reset(6, "soft", FREE_AIR)
    cfg = sim.config
    blend = cfg.deadband_blend
    assert blend > 0.0
    db = sim._db_comp.copy()
    gain = sim._valve_gain.copy()
    errors = np.linspace(-4.0 * blend, 4.0 * blend, 801)  # includes 0 exactly
    assert errors[400] == 0.0
    for j in range(3):
        unit = np.zeros(3)
        unit[j] = 1.0
        u = np.array([_valve_at_error(sim, e * unit)[j] for e in errors])
        assert u[400] == 0.0
        np.testing.assert_allclose(u, -u[::-1], atol=1e-15)  # odd
        s = math.copysign(1.0, cfg.position_gain / gain[j])
        assert np.all(np.diff(s * u) >= 0.0)  # monotone
        lipschitz = db[j] / blend + cfg.position_gain / abs(gain[j])
        assert np.abs(np.diff(u)).max() <= 1.001 * lipschitz * (errors[1] - errors[0])
        outside = np.abs(errors) >= blend
        opening = (np.abs(u[outside]) - db[j]) / (1.0 - db[j])
        np.testing.assert_allclose(opening, cfg.position_gain * np.abs(errors[outside]) / abs(gain[j]), rtol=1e-9)


@pytest.mark.parametrize("v", [(-3e-3, 0.0), (0.0, 3e-3), (5e-3, -2e-3)])
def test_valve_mapping_realises_the_requested_tool_velocity_in_free_air(sim, v):
    """Closed loop (IK + joint P loop + valves + arm): the drum centre moves at the requested (x, z) velocity within
    5 % after a 1 s transient, and the tool pitch stays put."""
    sim.reset(5, "soft", FREE_AIR)
    pos, pitch = [], []
    for _ in range(300):
        s = sim.step(sim.tool_velocity_to_valve(np.array(v)))
        assert not s.contact and not s.diverged
        pos.append(s.tool_position[[0, 2]])
        pitch.append(s.tool_pitch)
    vel = (pos[-1] - pos[100]) / (199 * sim.dt)
    assert np.linalg.norm(vel - np.array(v)) < 0.05 * np.linalg.norm(v), vel
    assert np.ptp(pitch) < 0.01


# -------------------------------------------------------------------------------- random events, drum motor
def test_event_draws_are_counter_based():
    """event_uniform is a function of (seed, stream, index) only: evaluation order does not matter, other seeds and
    streams give other numbers; uniform on (0, 1) and event_normal standard normal."""
    idx = np.arange(-50, 4000)
    fwd = np.array([K.event_uniform(11, 3, int(i)) for i in idx])
    rev = np.array([K.event_uniform(11, 3, int(i)) for i in idx[::-1]])[::-1]
    np.testing.assert_array_equal(fwd, rev)
    assert np.all((fwd > 0.0) & (fwd < 1.0))
    assert abs(fwd.mean() - 0.5) < 0.02 and abs(fwd.var() - 1.0 / 12.0) < 0.01
    other_seed = np.array([K.event_uniform(12, 3, int(i)) for i in idx])
    other_stream = np.array([K.event_uniform(11, 4, int(i)) for i in idx])
    assert not np.any(fwd == other_seed) and not np.any(fwd == other_stream)
    z = np.array([K.event_normal(11, 3, int(i)) for i in range(4000)])
    assert abs(z.mean()) < 0.06 and abs(z.std() - 1.0) < 0.04


def _drum_off_block(h: float, seconds: float, tool: ToolParams, seed: int = 1):
    """Spin the drum off the block (no cutting) for ``seconds`` at step ``h``; returns (speed ratio at each 1 ms
    instant (n,), model)."""
    g = GrindingModel(0.6, 0.5, 0.12, 0.1)
    g.reset(MaterialParams(), tool, seed=seed)
    every = int(round(1e-3 / h))
    ratios = []
    for k in range(int(round(seconds / h))):
        g.step(0.2, 0.5, h)
        if k % every == 0:
            ratios.append(g.speed_ratio)
    return np.array(ratios), g


def test_drum_speed_fluctuation_statistics_do_not_depend_on_the_physics_step():
    """The drum motor's OU speed fluctuation (std ``speed_cov``, correlation time ``speed_corr_s``) lives on its own
    time grid: h and h/2 give the same speed at the same instants, hence the same statistics."""
    tool = ToolParams(speed_cov=0.04, speed_corr_s=0.3, slip=0.0)
    a, ga = _drum_off_block(1e-3, 20.0, tool)
    b, gb = _drum_off_block(5e-4, 20.0, tool)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)  # (the clock sums h: rounding only)
    assert 0.02 < a.std() < 0.07
    assert abs(a.mean() - 1.0) < 0.03
    lag = 300  # one correlation time (samples of 1 ms): correlation about exp(-1)
    r = np.corrcoef(a[:-lag], a[lag:])[0, 1]
    assert 0.15 < r < 0.6
    # the drum angle integrates the same speed: h and h/2 differ only by the quadrature (≪ one pick pitch)
    assert abs(ga.angle - gb.angle) < 1e-3


def test_pass_gains_are_the_same_random_events_for_h_and_half_h():
    """A pick's per-pass force gain depends on (seed, pick, pass number) only: after the same physical time the
    drum has counted the same passes and drawn the same gains at h and h/2."""
    tool = ToolParams()
    _, ga = _drum_off_block(1e-3, 2.0, tool, seed=8)
    _, gb = _drum_off_block(5e-4, 2.0, tool, seed=8)
    np.testing.assert_array_equal(ga._teeth[K.T_PASS], gb._teeth[K.T_PASS])
    assert np.all(ga._teeth[K.T_PASS] >= 2)  # > 2 revolutions: every pick drew new passes
    np.testing.assert_array_equal(ga.gain, gb.gain)
    assert np.unique(ga.gain).size == ga.gain.size  # independent draws per pick


def test_drum_speed_droops_linearly_under_load_torque():
    """Motor droop: ω/ω_nom = 1 − slip · min(|M_y| / torque_ref, 2) for the drum torque of the last step, and the drum
    angle advances at that speed."""
    tool = ToolParams(speed_cov=0.0, slip=0.04, torque_ref=40.0)
    g = GrindingModel(0.6, 0.5, 0.12, 0.1)
    for m_y in (0.0, 10.0, -20.0, 40.0, -80.0, 200.0):
        g.reset(MaterialParams(), tool, seed=1)
        g._gs[K.GS_WRENCH + 4] = m_y  # the drum torque the motor sees from the previous step
        a0 = g.angle
        g.step(0.2, 0.5, 1e-3)
        want = 1.0 - 0.04 * min(abs(m_y) / 40.0, 2.0)
        assert g.speed_ratio == pytest.approx(want, abs=1e-12)
        assert g.angle - a0 == pytest.approx(g.omega * want * 1e-3, rel=1e-12)


def test_arc_shortcut_only_skips_picks_whose_every_sample_is_empty():
    """``grinding_step`` skips the force quadrature of a pick when ``_arc_may_cut`` is False; that is exact only if
    no sample :func:`_pick_sample` could take on the swept arc cuts. Checked on a rough cut surface, many drum
    poses and picks, sampling each skipped arc densely."""
    g = GrindingModel(0.6, 0.5, 0.12, 0.1)
    g.reset(MaterialParams(), ToolParams(), seed=3)
    rng = np.random.default_rng(0)
    g.height[:] -= rng.uniform(0.0, 2e-3, g.height.shape)  # a rough, already-cut surface
    gp, teeth, height, strength = g._gp, g._teeth, g.height, g.strength
    x0, dx = gp[K.GP_X0], gp[K.GP_DX]
    skipped = 0
    for _ in range(400):
        k = int(rng.integers(teeth.shape[1]))
        r = teeth[K.T_RADIUS, k]
        j = int(teeth[K.T_STRIP, k])
        a0 = rng.uniform(-0.5 * np.pi, 0.5 * np.pi - 0.05)
        a1 = min(a0 + rng.uniform(0.001, 0.05), 0.5 * np.pi)
        cx = rng.uniform(x0 + 0.1, x0 + 0.4)
        cz = float(height[j].max()) + r + rng.uniform(-4e-3, 1e-3)  # from just clear to 4 mm deep
        xa, xb = cx - r * math.sin(a0), cx - r * math.sin(a1)
        z_low = cz - r * (1.0 if a0 <= 0.0 <= a1 else max(math.cos(a0), math.cos(a1)))
        node = int(np.floor((xb - x0) / dx))
        pre = float(height[j, node]) + rng.uniform(0.0, 1e-4)
        if K._arc_may_cut(height, j, x0, dx, xa, xb, z_low, node, pre):
            continue
        skipped += 1
        for a in np.linspace(a0, a1, 25):
            for nd, pr in ((-1, 0.0), (node, pre)):
                acc = np.zeros(11)
                assert not K._pick_sample(gp, teeth, height, strength, k, a, cx, cz, 0.0, -1e-3, 0.5, 1.0, nd, pr,
                                          acc, 1.0)
                assert not acc.any()
    assert 50 < skipped < 400  # both branches were exercised
