"""Compiled kernels (fdn_env.kernels) against the pure-Python reference implementations they replace."""

from __future__ import annotations

import math
import random
import subprocess
import sys

import numpy as np
import pytest

from fdn_env import kernels as K
from fdn_env.grinding import GrindingModel, MaterialParams, ToolParams
from fdn_env.hydraulics import HydraulicActuator, default_actuator_params, pack_actuators, unpack_actuators
from fdn_env.sensors import SensorParams, SensorSuite
from fdn_env.sim import GrindingSimulator

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi


class _BufferedRandom(random.Random):
    """``random.Random`` whose ``random()`` replays a recorded stream (CPython's own lognormvariate/uniform on it)."""

    def __init__(self, values):
        super().__init__(0)
        self._values = list(values)
        self._i = 0

    def random(self):
        v = self._values[self._i]
        self._i += 1
        return v


class _ReferenceGrinding:
    """The original pure-Python GrindingModel step, on list copies of a freshly reset model's state."""

    def __init__(self, g: GrindingModel):
        self.material, self.tool = g.material, g.tool
        self.x0, self.dx, self.nx, self.omega, self.n_teeth = g.x0, g.dx, g.nx, g.omega, g.n_teeth
        self.height = g.height.tolist()
        self.strength = g.strength.tolist()
        twin = random.Random()
        twin.setstate(g.rand.getstate())  # the model refills its buffer from the same stream
        self.rand = _BufferedRandom(g._rbuf.tolist() + [twin.random() for _ in range(40000)])
        self.angle = g.angle
        for name in ("tooth_offset", "tooth_radius", "tooth_y", "tooth_lean", "gain", "chip_smooth"):
            setattr(self, name, getattr(g, name).tolist())
        self.chip_steps = [int(v) for v in g.chip_steps]
        self.chip_factor = g.chip_factor.tolist()
        self.engaged_recent = [int(v) for v in g.engaged_recent]
        self.removed_volume = g.removed_volume
        self._gain_mu, self._gain_sigma = g._gain_mu, g._gain_sigma
        self._lp1 = [0.0] * 6
        self._lp2 = [0.0] * 6
        self._pose = None
        self._speed = float(g._gs[K.GS_SPEED])

    def step(self, cx: float, cy: float, cz: float, h: float) -> tuple[float, float, float, float, float, float]:
        """Advance the drum by ``h`` [s] at centre (cx, cy, cz) [m]; returns the wrench on the tool (base frame).

        Returns:
            ``(fx, fy, fz, mx, my, mz)``: force [N] and moment about the drum centre [Nm].
        """
        mat = self.material
        body_cx, body_cz = cx, cz
        pose = self._pose
        if pose is None:
            pose = self._pose = [cx, cz]
        else:
            beta = h / (h + mat.engagement_tau_s)
            pose[0] += beta * (cx - pose[0])
            pose[1] += beta * (cz - pose[1])
        cx, cz = pose[0], pose[1]
        H = self.height
        S = self.strength
        dx = self.dx
        x0 = self.x0
        nx = self.nx
        rnd = self.rand
        tool = self.tool
        w = self._speed
        load = min(abs(self._lp2[4]) / tool.torque_ref, 2.0)
        ratio = max(1.0 + w - tool.slip * load, 0.2)
        da = self.omega * h * ratio
        xi = math.sqrt(3.0) * (2.0 * rnd.random() - 1.0)
        self._speed = w - w * h / tool.speed_corr_s + tool.speed_cov * math.sqrt(2.0 * h / tool.speed_corr_s) * xi
        a_prev_base = self.angle
        self.angle = a_prev_base + da
        if self.angle > math.pi:
            self.angle -= TWO_PI
        b = self.tool.width
        kc = mat.kc
        mc = mat.mc
        kte = mat.kte
        kr = mat.kr
        ka = mat.ka
        fcap = mat.fracture_force
        lace = self.n_teeth / tool.lacing  # per-pick chip / slot-mean chip (kerf b * lacing / n)
        frag_sigma = math.sqrt(math.log(1.0 + mat.frag_cov**2))
        frag_mu = -0.5 * frag_sigma * frag_sigma
        fx = fy = fz = mx = my = mz = 0.0
        inv_dx = 1.0 / dx
        for k in range(self.n_teeth):
            a0 = a_prev_base + self.tooth_offset[k]
            a0 = (a0 + math.pi) % TWO_PI - math.pi
            a1 = a0 + da
            if a1 <= -HALF_PI or a0 >= HALF_PI:
                continue
            if a0 < -HALF_PI:  # the tooth enters the lower half: a new pass
                g_pass = rnd.lognormvariate(self._gain_mu, self._gain_sigma)
                if rnd.random() < mat.miss_prob:
                    g_pass *= mat.miss_gain
                self.gain[k] = g_pass
                self.chip_steps[k] = 0  # a fresh chip at the start of the pass
                a0 = -HALF_PI
            if a1 > HALF_PI:
                a1 = HALF_PI
            Rk = self.tooth_radius[k]
            x_hi = cx - Rk * math.sin(a0)
            x_lo = cx - Rk * math.sin(a1)
            i_lo = int(math.ceil((x_lo - x0) * inv_dx))
            i_hi = int(math.floor((x_hi - x0) * inv_dx))
            if i_lo < 0:
                i_lo = 0
            if i_hi > nx - 1:
                i_hi = nx - 1
            area = 0.0
            wsum = 0.0
            R2 = Rk * Rk
            for i in range(i_lo, i_hi + 1):
                d = x0 + i * dx - cx
                zt = cz - math.sqrt(R2 - d * d) if d * d < R2 else cz
                hh = H[i] - zt
                if hh > 0.0:
                    H[i] = zt
                    area += hh
                    wsum += hh * S[i]
            if area > 0.0:
                self.engaged_recent[k] = 6
                s_eff = wsum / area
                area *= dx
                arc = Rk * (a1 - a0)
                chip = area / arc
                cs = self.chip_smooth[k]
                cs += 0.3 * (chip - cs)
                self.chip_smooth[k] = cs
                self.removed_volume += area * b
                if self.chip_steps[k] <= 0:  # the chip fragment broke off: a new one of random life and size
                    lo, hi = mat.chip_duration_s
                    self.chip_steps[k] = max(1, int(rnd.uniform(lo, hi) / h))
                    frag = rnd.lognormvariate(frag_mu, frag_sigma)
                    if rnd.random() < mat.chip_rate:  # brittle breakout of a large chunk
                        frag *= rnd.uniform(*mat.chip_amp)
                    self.chip_factor[k] = frag
                ce = cs if cs > 2e-6 else 2e-6
                ft = s_eff * b * (kc * chip * (ce * lace * 1e3) ** (-mc) + kte / lace)
            elif self.engaged_recent[k] > 0:
                self.engaged_recent[k] -= 1
                s_eff = self.strength_at(cx)
                ft = s_eff * b * kte / lace
            else:
                continue
            if self.chip_steps[k] > 0:
                self.chip_steps[k] -= 1
                ft *= self.chip_factor[k]
            ft *= self.gain[k]
            cap = fcap * s_eff if s_eff > 0.0 else fcap
            ft = cap * math.tanh(ft / cap)
            am = 0.5 * (a0 + a1)
            ca = math.cos(am)
            sa = math.sin(am)
            fr = kr * ft
            fxk = ft * ca + fr * sa
            fzk = -ft * sa + fr * ca
            fyk = ka * ft * self.tooth_lean[k]
            rx = -Rk * sa
            rz = -Rk * ca
            ry = self.tooth_y[k]
            fx += fxk
            fy += fyk
            fz += fzk
            mx += ry * fzk - rz * fyk
            my += rz * fxk - rx * fzk
            mz += rx * fyk - ry * fxk
        # elastic contact of the drum body with uncut material (rare: too fast a plunge or feed)
        fex, fez = self._body_contact(body_cx, body_cz)
        fx += fex
        fz += fez
        # pick-holder / crushed-zone compliance: critically damped 2nd-order low-pass (two equal 1st-order stages)
        alpha = h / (h + 1.0 / (TWO_PI * mat.contact_filter_hz * 1.554))
        l1 = self._lp1
        l2 = self._lp2
        raw = (fx, fy, fz, mx, my, mz)
        for j in range(6):
            l1[j] += alpha * (raw[j] - l1[j])
            l2[j] += alpha * (l1[j] - l2[j])
        self.wrench = (l2[0], l2[1], l2[2], l2[3], l2[4], l2[5])
        return self.wrench

    def strength_at(self, x: float) -> float:
        """Block strength factor at ``x`` [m] (nearest column; 0 off the block)."""
        i = int((x - self.x0) / self.dx)
        if 0 <= i < self.nx:
            return self.strength[i]
        return 0.0

    _BODY_ANGLES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25)

    def _body_contact(self, cx: float, cz: float) -> tuple[float, float]:
        """Penalty force [N] (x, z) of the drum body on material above its circle, sampled at a few angles."""
        Rb = self.tool.radius - self.tool.protrusion
        k = self.material.contact_stiffness * self.tool.width * Rb * 0.25
        fx = fz = 0.0
        for a in self._BODY_ANGLES:
            x = cx - Rb * math.sin(a)
            i = int((x - self.x0) / self.dx)
            if 0 <= i < self.nx:
                pen = self.height[i] - (cz - Rb * math.cos(a))
                if pen > 0.0:
                    f = k * pen * self.strength[i]
                    fx += f * math.sin(a)
                    fz += f * math.cos(a)
        return fx, fz


def _drum_path(n, seed):
    """A plunge + traverse drum-centre path (x, z) [m] through the block top at 0.12 m, with arm vibration."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    x = 1.0 - 1.5e-3 * k * 1e-3 + 2e-5 * rng.standard_normal(n)
    z = 0.12 + 0.075 + 0.002 - np.minimum(k * 1e-3 * 0.01, 0.014) + 2e-5 * rng.standard_normal(n)
    return x, z


@pytest.mark.parametrize("chip_rate", [0.0, 0.2])
def test_grinding_kernel_matches_the_python_reference(chip_rate):
    mat = MaterialParams(chip_rate=chip_rate, strength_scale=2.0)
    g = GrindingModel(0.6, 0.5, 0.12, 0.1)
    g.reset(mat, ToolParams(), seed=3, precut=(1.08, 1.0, 0.12 - 0.01 + 0.075))
    ref = _ReferenceGrinding(g)
    x, z = _drum_path(3000, 0)
    got = np.array([g.step(a, 0.0, b, 1e-3) for a, b in zip(x, z, strict=True)])
    want = np.array([ref.step(a, 0.0, b, 1e-3) for a, b in zip(x, z, strict=True)])
    assert np.abs(want[:, 0]).max() > 10.0  # it cut
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(g.height, ref.height, rtol=0, atol=1e-15)
    assert g.removed_volume == pytest.approx(ref.removed_volume, rel=1e-12)
    np.testing.assert_allclose(g.gain, ref.gain, rtol=1e-12)
    # same position in the random stream (the model's buffer may have been refilled, shifting its cursor)
    cur = int(g._gs[K.GS_RCURSOR])
    assert g._rbuf[cur - 1] == ref.rand._values[ref.rand._i - 1]
    assert g._rbuf[cur] == ref.rand._values[ref.rand._i]
    assert ref.rand._i > 3000  # one drum-speed draw per step + the per-pass draws
    if chip_rate > 0:
        assert ref.rand._i > 50  # chipping draws exercised


def test_grinding_random_buffer_refills_in_stream_order():
    g = GrindingModel(0.6, 0.5, 0.12, 0.1)
    g.reset(MaterialParams(chip_rate=1.0), ToolParams(), seed=5, precut=(1.08, 1.0, 0.12 - 0.01 + 0.075))
    twin = random.Random()
    twin.setstate(g.rand.getstate())
    first = g._rbuf.copy()
    g._gs[K.GS_RCURSOR] = 4000.0
    g.ensure_randoms()
    np.testing.assert_array_equal(g._rbuf[:96], first[4000:])
    np.testing.assert_array_equal(g._rbuf[96:], [twin.random() for _ in range(4000)])


def test_hydraulic_kernel_matches_the_python_actuator():
    rng = np.random.default_rng(1)
    acts = [HydraulicActuator(p) for p in default_actuator_params()]
    for a, q in zip(acts, (-0.9, 1.5, -0.6), strict=True):
        a.set_equilibrium(q, 800.0, 5e6)
    hp, hs = pack_actuators(acts)
    ref = [HydraulicActuator(p) for p in default_actuator_params()]
    for a, r in zip(acts, ref, strict=True):
        r.pressure_a, r.pressure_b, r.spool = a.pressure_a, a.pressure_b, a.spool
    for _ in range(2000):
        for j, (r, q0) in enumerate(zip(ref, (-0.9, 1.5, -0.6), strict=True)):
            u, q, qd, ps = rng.uniform(-1, 1), q0 + rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5), 18e6
            tau = K.hydraulic_step(hp[j], hs[j], u, q, qd, ps, 1e-3)
            assert tau == pytest.approx(r.step(u, q, qd, ps, 1e-3), rel=1e-12, abs=1e-9)
            assert K.seal_friction(hp[j], hs[j], q, qd) == pytest.approx(r.seal_friction_torque(q, qd), rel=1e-12)
    unpack_actuators(hs, acts)
    for a, r in zip(acts, ref, strict=True):
        assert a.pressure_a == pytest.approx(r.pressure_a, rel=1e-12)
        assert a.pressure_b == pytest.approx(r.pressure_b, rel=1e-12)
        assert a.spool == pytest.approx(r.spool, rel=1e-12)


def test_sensor_read_equals_the_three_methods():
    a = SensorSuite(SensorParams(), np.random.default_rng(9))
    b = SensorSuite(SensorParams(), np.random.default_rng(9))
    rng = np.random.default_rng(0)
    for _ in range(250):  # crosses the pre-drawn block boundary
        q, dp, ft = rng.normal(size=6), rng.normal(size=6) * 1e6, rng.normal(size=6) * 50
        qa, dpa, fta = a.read(q, dp, ft, 0.01)
        np.testing.assert_array_equal(qa, b.encoders(q))
        np.testing.assert_array_equal(dpa, b.pressures(dp))
        np.testing.assert_array_equal(fta, b.force_torque(ft, 0.01))
    # and the block draws are the one-call-at-a-time draws of the original code
    b = SensorSuite(SensorParams(), np.random.default_rng(9))
    c = SensorSuite(SensorParams(), np.random.default_rng(9))
    p = c.params
    for _ in range(3):
        noisy = np.zeros(6) + c.dp_offset + c.rng.normal(0.0, p.dp_noise_std, 6)
        np.testing.assert_array_equal(np.round(noisy / p.dp_lsb) * p.dp_lsb, b.pressures(np.zeros(6)))
        c.ft_drift += c.rng.normal(0.0, p.ft_drift_frac_per_sqrt_s * math.sqrt(0.01), 6) * c.ft_fs
        want = np.zeros(6) + c.ft_bias + c.ft_drift + c.rng.normal(0.0, p.ft_noise_frac, 6) * c.ft_fs
        np.testing.assert_array_equal(want, b.force_torque(np.zeros(6), 0.01))


def test_sensor_read_equals_pressures_with_lines_and_ripple():
    """The compiled Δp chain (per-joint lines, aliased ripple) is the Python reference, reading for reading."""
    prm = SensorParams(line_hz=(4.0, 5.5, 7.0, 8.5, 10.0, 0.0), line_zeta=(0.5, 0.6, 0.7, 0.8, 0.9, 0.7),
                       ripple_pa=8.0e3, ripple_hz=230.0)
    a = SensorSuite(prm, np.random.default_rng(4))
    b = SensorSuite(prm, np.random.default_rng(4))
    rng = np.random.default_rng(1)
    dp = rng.normal(size=6) * 1e6
    for _ in range(300):
        dp = dp + rng.normal(size=6) * 2e5
        q, ft = rng.normal(size=6), rng.normal(size=6) * 50
        qa, dpa, fta = a.read(q, dp, ft, 0.01)
        np.testing.assert_array_equal(qa, b.encoders(q))
        np.testing.assert_array_equal(dpa, b.pressures(dp, 0.01))
        np.testing.assert_array_equal(fta, b.force_torque(ft, 0.01))
    np.testing.assert_array_equal(a.line_state, b.line_state)
    assert not np.allclose(a.line_state[:5, 1], 0.0)  # the lines are live (non-zero rate state)


def _reference_valve(sim, v, q, qd, qref, active):
    """The original numpy tool_velocity_to_valve arithmetic."""
    from fdn_env.arm_model import planar_jacobian

    cfg = sim.config
    if not active:
        qref = q.copy()
    jac = planar_jacobian(sim.geometry, q[0], q[1], q[2])
    target = np.array([v[0], v[1], 0.0])
    qd_des = jac.T @ np.linalg.solve(jac @ jac.T + cfg.ik_damping**2 * np.eye(3), target)
    limit = 0.8 * np.abs(sim._valve_gain) * (1.0 - sim._db_comp)
    over = float(np.max(np.abs(qd_des) / limit))
    if over > 1.0:
        qd_des = qd_des / over
    qref = qref + qd_des * sim.dt
    err = np.clip(qref - q, -cfg.max_ref_error, cfg.max_ref_error)
    gain = sim._valve_gain
    u = qd_des / gain + cfg.position_gain * err / gain + cfg.velocity_gain * (qd_des - qd) / gain
    db = sim._db_comp
    u = np.where(np.abs(u) > 1e-4, np.sign(u) * db + u * (1.0 - db), 0.0)
    return np.clip(u, -1.0, 1.0), q + err


def test_valve_mapping_kernel_matches_the_numpy_reference():
    sim = GrindingSimulator()
    sim.reset(0, "soft", {"start": "above", "seconds": 10})
    rng = np.random.default_rng(2)
    for k in range(200):
        v = rng.uniform(-1e-2, 1e-2, 2)
        q = sim.data.qpos[1:4].copy()
        qd = sim.data.qvel[1:4].copy()
        want, qref = _reference_valve(sim, v, q, qd, sim._qref.copy(), sim._ik_active)
        got = sim.tool_velocity_to_valve(v)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sim._qref, qref, rtol=1e-12)
        if k % 3 == 0:
            sim.step(got)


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
    out = [subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, check=True).stdout.strip()
           for _ in range(2)]
    assert out[0] == out[1] and len(out[0]) == 64


def test_drum_speed_fluctuates_and_droops_under_load():
    """The hydraulic drum motor: OU speed fluctuation of about ``speed_cov``, and slip proportional to the torque."""
    g = GrindingModel(0.6, 0.5, 0.12, 0.1)
    g.reset(MaterialParams(), ToolParams(speed_cov=0.04, speed_corr_s=0.3, slip=0.0), seed=1)
    ratios = []
    for _ in range(20000):  # 20 s off the block (no load)
        g.step(0.2, 0.0, 0.5, 1e-3)
        ratios.append(g._gs[K.GS_SPEED_RATIO])
    ratios = np.array(ratios)
    assert 0.02 < ratios.std() < 0.07
    assert abs(ratios.mean() - 1.0) < 0.03
    lag = int(0.3 / 1e-3)  # correlation at one correlation time is about exp(-1)
    r = np.corrcoef(ratios[:-lag], ratios[lag:])[0, 1]
    assert 0.15 < r < 0.6
    g.reset(MaterialParams(), ToolParams(speed_cov=0.0, slip=0.04, torque_ref=40.0), seed=1)
    g._gs[K.GS_WRENCH + 4] = -20.0  # half the reference drum torque
    g.step(0.2, 0.0, 0.5, 1e-3)
    assert g._gs[K.GS_SPEED_RATIO] == pytest.approx(1.0 - 0.02, abs=1e-6)


def test_missed_engagements_scale_the_pass_gain():
    mat = MaterialParams(miss_prob=1.0, miss_gain=0.1, pass_cov=0.2)
    g = GrindingModel(0.6, 0.5, 0.12, 0.1)
    g.reset(mat, ToolParams(), seed=2)
    for _ in range(2000):  # > 3 revolutions: every tooth starts new passes
        g.step(0.2, 0.0, 0.5, 1e-3)
    assert np.all(g.gain < 0.3) and np.all(g.gain > 0.02)
