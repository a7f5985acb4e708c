"""Tests of the regenerative pick-cutting model (fdn_env.grinding, kernel fdn_env.kernels.grinding_step).

The model is driven kinematically: a prescribed drum-centre path ``GrindingModel.step(cx, cz, h)`` (base x–z, m),
no arm and no MuJoCo, so every check isolates the cutting physics. The block spans x 0.6–1.1 m with its surface at
``TOP``; the drum traverses −x at a fixed centre height ``TOP - depth + R``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from fdn_env import kernels as _k
from fdn_env.grinding import DRUM_PATHS, GrindingModel, MaterialParams, ToolParams, strength_field
from fdn_env.sessions import sample_session

TOP = 0.12
R = 0.075
X_END = 1.1  # +x end of the block
DEPTH = 0.013
STEADY = {"speed_cov": 0.0, "slip": 0.0}  # constant drum speed
UNIFORM = {"pass_cov": 0.0, "field_cov": 0.0, "fine_cov": 0.0}  # homogeneous block, no pass-to-pass scatter
IDEAL = {"runout": 0.0, "pitch_jitter": 0.0}  # equal pick radii, exact angular pitch


def _model(material=None, tool=None, seed=0, precut_depth=None):
    """A reset model; ``precut_depth`` [m]: start inside a slot ending at a drum centre at x = 1.0."""
    g = GrindingModel(0.6, 0.5, TOP, 0.1)
    precut = None if precut_depth is None else (1.08, 1.0, TOP - precut_depth + R)
    g.reset(material or MaterialParams(), tool or ToolParams(), seed=seed, precut=precut)
    return g


def _traverse(g, depth, feed, seconds, h=1e-3, x0=1.0, record=None):
    """Drive the drum −x from ``x0`` at ``feed`` [m/s] for ``seconds`` at centre height ``TOP - depth + R``.

    Returns the (n, 6) step wrenches; ``record(g)`` (optional) is called after each step and its results are
    returned as a list too."""
    cz = TOP - depth + R
    n = int(round(seconds / h))
    forces = np.empty((n, 6))
    out = []
    for k in range(n):
        forces[k] = g.step(x0 - feed * (k + 1) * h, cz, h)
        if record is not None:
            out.append(record(g))
    return (forces, out) if record is not None else forces


def _strip_removal(g):
    """A ``record`` for :func:`_traverse`: (n_strips,) volume [m³] each kerf strip lost in the step."""
    last = [g.height.copy()]
    wk = g.tool.width / g.n_strips

    def rec(m):
        dv = (last[0] - m.height).sum(axis=1) * m.dx * wk
        last[0] = m.height.copy()
        return dv

    return rec


def _rev_s(tool):
    """One drum revolution at nominal speed, s."""
    return 60.0 / tool.rpm


def _omega(tool):
    """Nominal drum speed, rad/s."""
    return tool.rpm * 2 * math.pi / 60.0


# ------------------------------------------------------------------------------------------- no contact, geometry
def test_no_force_and_no_removal_above_the_surface():
    g = _model()
    cz = TOP + R + 0.002
    f = np.array([g.step(1.0 - 1e-3 * k * 1e-3, cz, 1e-3) for k in range(2000)])
    assert np.all(f == 0.0)
    assert g.removed_volume == 0.0 and g.engaged_picks == 0
    assert g.surface_clearance(1.0, cz) == pytest.approx(0.002 - (max(g.tooth_radius) - R), abs=1e-5)
    assert g.surface_clearance(1.0, TOP + R - 0.001) < 0.0  # overlap reads negative


def test_material_removal_rate_matches_geometry():
    """Over whole drum revolutions the block loses width × depth per unit advance, the depth of each kerf strip set
    by the longest pick of that strip (session-drawn drums: tip runout 0.2–0.5 mm, far above the chip per pass)."""
    for session, seed in (("soft", 1), ("stiff", 2)):
        p = sample_session(session, np.random.default_rng(seed))
        tool, feed = p.tool, p.plan.feed
        g = _model(p.material, tool, seed=seed)
        cz = TOP - DEPTH + R
        # enter the block from its +x end at 10 mm/s until the kerf front is fully inside, settle one revolution
        # at the session feed, then measure over 6 revolutions at whole-revolution boundaries of the drum angle
        x, h = X_END + R + 0.005, 1e-3
        while x > X_END - 0.005:
            x -= 10e-3 * h
            g.step(x, cz, h)
        x_slow = x
        for _ in range(int(_rev_s(tool) / h)):
            x -= feed * h
            g.step(x, cz, h)
        a0, v0, x_start = g.angle, g.removed_volume, x
        while g.angle < a0 + 6 * 2 * math.pi:
            x -= feed * h
            g.step(x, cz, h)
        advance = x_start - x
        ns = tool.n_strips
        r_long = np.array([g.tooth_radius[j::ns].max() for j in range(ns)])  # pick k cuts strip k mod n_strips
        depth_strip = TOP - (cz - r_long)
        expected = tool.width / ns * depth_strip.sum() * advance
        assert g.removed_volume - v0 == pytest.approx(expected, rel=0.01), session
        # the kerf floor of each strip lies on its longest pick's circle, and nothing is cut deeper
        slow = (g.column_x() >= x) & (g.column_x() <= x_slow)  # under the drum bottom at the session feed
        assert slow.sum() >= 2
        np.testing.assert_allclose(g.height[:, slow].min(axis=1), cz - r_long, atol=3e-6)
        assert np.all(g.height >= (cz - r_long)[:, None] - 1e-12)
        hm = g.height_map()
        y = -g.half_width_y + (np.arange(hm.shape[1]) + 0.5) * (2 * g.half_width_y / hm.shape[1])
        touched = (hm < TOP - 1e-9).any(axis=0)
        assert hm.shape[0] == g.nx and touched.any()
        assert np.all(np.abs(y[touched]) <= 0.5 * tool.width)


def test_regenerative_chip_equals_the_advance_since_the_previous_pick_of_the_strip():
    """Each pass cuts the surface the previous pick of its strip left: its chip (removed area / depth) equals the drum
    advance since that pick's pass — with an uneven pick spacing too — so its mean is feed / (passes per strip per
    revolution)."""
    tool = ToolParams(n_strips=2, lacing=3, runout=0.0, pitch_jitter=0.08, **STEADY)
    g = _model(MaterialParams(**UNIFORM), tool, precut_depth=DEPTH)
    feed, h = 1.5e-3, 1e-3
    wk = tool.width / tool.n_strips
    _, rec = _traverse(g, DEPTH, feed, 8 * _rev_s(tool), h=h, record=_strip_removal(g))
    dv = np.array(rec)  # (steps, n_strips) volume removed per strip in each step
    t = h * np.arange(1, dv.shape[0] + 1)
    chips, advances = [], []
    for j in range(tool.n_strips):
        active = dv[:, j] > 0.0
        starts = np.flatnonzero(active & ~np.r_[False, active[:-1]])  # first step of each pass
        ends = np.r_[starts[1:], dv.shape[0]]
        vol = np.array([dv[s:e, j].sum() for s, e in zip(starts, ends, strict=True)])
        keep = t[starts] > _rev_s(tool) + 0.05  # the first revolution cuts the pre-cut slot's front
        keep[-1] = False  # the last pass may be incomplete
        idx = np.flatnonzero(keep)
        chips.append(vol[idx] / (wk * DEPTH))
        advances.append(feed * (t[starts[idx]] - t[starts[idx - 1]]))
    chips, advances = np.concatenate(chips), np.concatenate(advances)
    assert chips.size >= 30
    assert np.ptp(advances) > 0.2 * advances.mean()  # the spacing error makes the chips uneven ...
    np.testing.assert_allclose(chips, advances, rtol=0.04)  # ... and each chip follows its own gap
    f_rev = feed * _rev_s(tool)
    assert chips.mean() == pytest.approx(f_rev / tool.lacing, rel=0.02)


def test_kerf_strips_are_cut_in_helical_order_across_the_drum_width():
    """Pick k sits at 2πk/n in strip k mod n_strips: the cut moves one strip across the width per pick pitch (always
    the same way, wrapping at the drum's edge), so each strip is cut ``lacing`` times per revolution at evenly spaced
    times."""
    tool = ToolParams(n_strips=4, lacing=3, **IDEAL, **STEADY)
    g = _model(MaterialParams(**UNIFORM), tool, precut_depth=DEPTH)
    assert g.n_teeth == 12
    h = 1e-3
    _, rec = _traverse(g, DEPTH, 1.5e-3, 3 * _rev_s(tool), h=h, record=_strip_removal(g))
    cut = np.array(rec) > 0.0
    first = (cut & ~np.r_[np.zeros((1, tool.n_strips), bool), cut[:-1]])[int(_rev_s(tool) / h):]  # pass starts
    steps, strips = np.nonzero(first)
    order = np.argsort(steps, kind="stable")
    steps, strips = steps[order], strips[order]
    turn = np.diff(strips) % tool.n_strips
    assert np.all(turn == turn[0]) and turn[0] in (1, tool.n_strips - 1)  # j → j ∓ 1 → ... → wraps: a helix
    pitch = _rev_s(tool) / tool.n_teeth / h  # steps between successive picks
    np.testing.assert_allclose(np.diff(steps), pitch, atol=1.5)
    # and the layout bounds: tip radii within the runout band
    t2 = ToolParams(n_strips=6, lacing=4, runout=0.3e-3)
    g2 = _model(tool=t2)
    assert g2.n_teeth == 24 and np.ptp(g2.tooth_radius) <= 2 * t2.runout + 1e-12
    assert np.all(np.abs(g2.tooth_radius - t2.radius) <= t2.runout)


# ------------------------------------------------------------------------------------------- forces
def test_cutting_force_directions_and_session_scaling():
    """Session-drawn soft and stiff blocks at their feeds: the block resists the −x feed (+x on the tool), the cutting
    torque opposes the drum's +y rotation, the net vertical force pushes the drum out; the force comes in tooth-pass
    pulses; the stiff block (≈3× strength, ≈0.3× feed, thinner chips) costs more energy per removed volume than its
    strength alone explains (Kienzle size effect); and at a fixed path the force is proportional to the strength."""
    energy, strength, feeds = {}, {}, {}
    for session in ("soft", "stiff"):
        p = sample_session(session, np.random.default_rng(3))
        strength[session], feeds[session] = p.material.strength_scale, p.plan.feed
        tool = replace(p.tool, **STEADY)
        g = _model(p.material, tool, seed=3, precut_depth=p.plan.d_z)
        f = _traverse(g, p.plan.d_z, p.plan.feed, 6.0)[1500:]
        assert f[:, 0].mean() > 5.0, session
        assert f[:, 4].mean() < 0.0, session
        assert f[:, 2].mean() > 0.0, session
        assert f[:, 0].std() > 0.3 * f[:, 0].mean(), session  # pick passes: a pulsed, not a steady, force
        power = -f[:, 4].mean() * g.omega  # cutting power, W (the drum turns at its nominal speed here)
        energy[session] = power / (tool.width * p.plan.d_z * p.plan.feed)  # specific energy, J/m³
    assert 5e6 < energy["soft"] < 1e8  # order of the Kienzle k_c of cast gypsum (16 MPa at 1 mm chips)
    # per unit strength the thinner stiff-session chips cost more (size effect, exponent 0 < m_c < 1), but less than
    # in proportion to the feed (the force still grows with the chip)
    per_strength = (energy["stiff"] / strength["stiff"]) / (energy["soft"] / strength["soft"])
    assert 1.15 < per_strength < feeds["soft"] / feeds["stiff"]
    # homogeneity: strength scales every force (picks and body), the geometry is the same
    base = MaterialParams()
    fa = _traverse(_model(base, ToolParams(**STEADY), precut_depth=DEPTH), DEPTH, 1.5e-3, 2.0)
    fb = _traverse(_model(replace(base, strength_scale=3.0), ToolParams(**STEADY), precut_depth=DEPTH),
                   DEPTH, 1.5e-3, 2.0)
    np.testing.assert_allclose(fb, 3.0 * fa, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("n_strips,lacing", [(2, 3), (4, 3)])
def test_tooth_pass_frequency_dominates_the_spectrum(n_strips, lacing):
    """An ideal drum in a homogeneous block: the helix spaces all n = n_strips × lacing picks evenly and every strip
    is cut alike, so the force repeats every 1/n revolution — the line is at the total pick-pass frequency n·f_rot,
    not at the per-strip pass frequency lacing·f_rot (which carries no line at all)."""
    tool = ToolParams(n_strips=n_strips, lacing=lacing, **IDEAL, **STEADY)
    g = _model(MaterialParams(**UNIFORM), tool, precut_depth=DEPTH)
    fx = _traverse(g, DEPTH, 1.5e-3, 12.0)[2000:, 0]
    spec = np.abs(np.fft.rfft((fx - fx.mean()) * np.hanning(fx.size))) ** 2
    freqs = np.fft.rfftfreq(fx.size, 1e-3)
    f_rot = tool.rpm / 60.0
    f_peak = freqs[np.argmax(spec)]
    assert f_peak == pytest.approx(tool.n_teeth * f_rot, rel=0.02)
    near = np.abs(freqs - lacing * f_rot) < 0.15
    assert spec[near].max() < 1e-3 * spec.max()


def test_tip_runout_moves_the_force_to_drum_revolution_harmonics():
    """Session drums carry 25–49 picks, so the ideal pick-pass line n·f_rot lies at 40–80 Hz; but their tip runout
    (0.2–0.5 mm) is several times the chip per pass (< 0.16 mm), so the longest pick of each strip takes most of the
    chip and the force repeats once per revolution: most of its fluctuation energy moves below 15 Hz, onto low
    revolution harmonics. The same drum without runout keeps its energy at n·f_rot."""
    p = sample_session("stiff", np.random.default_rng(0))
    material = replace(p.material, **UNIFORM)
    f_rot = p.tool.rpm / 60.0
    share, peak = {}, {}
    for name, runout in (("runout", p.tool.runout), ("ideal", 0.0)):
        tool = replace(p.tool, runout=runout, pitch_jitter=0.0, **STEADY)
        g = _model(material, tool, seed=0, precut_depth=p.plan.d_z)
        fx = _traverse(g, p.plan.d_z, p.plan.feed, 10.0)[2000:, 0]
        spec = np.abs(np.fft.rfft((fx - fx.mean()) * np.hanning(fx.size))) ** 2
        freqs = np.fft.rfftfreq(fx.size, 1e-3)
        share[name] = spec[(freqs >= 0.5) & (freqs <= 15.0)].sum() / spec[freqs >= 0.5].sum()
        peak[name] = freqs[np.argmax(np.where(freqs >= 0.5, spec, 0.0))]
    assert tool.n_teeth * f_rot > 40.0
    assert peak["ideal"] == pytest.approx(tool.n_teeth * f_rot, rel=0.02) and share["ideal"] < 0.02
    assert share["runout"] > 0.5 and peak["runout"] < 15.0
    harmonic = peak["runout"] / f_rot
    assert abs(harmonic - round(harmonic)) < 0.05


def test_process_damping_opposes_the_drum_normal_velocity():
    """Process damping (flank ploughing, F ∝ C_pd w v_n / v_c) in a steady cut: the force difference between moving
    into and out of the material is dissipative (opposes the velocity), and it is one-sided — a pick's flank pushes
    the drum out of the material while the pick moves into it and never pulls the drum in."""
    tool = ToolParams(**IDEAL, **STEADY)
    mat = MaterialParams(**UNIFORM)
    on = _model(mat, tool, precut_depth=DEPTH)
    off = _model(replace(mat, process_damping=0.0), tool, precut_depth=DEPTH)
    feed, h, u = 1.5e-3, 1e-3, 0.5e-3
    cz = TOP - DEPTH + R
    x = 1.0
    for _ in range(int(_rev_s(tool) / h)):  # one revolution to the steady cut
        x -= feed * h
        on.step(x, cz, h)
        off.step(x, cz, h)
    dmp = {v: [] for v in ((-2 * u, 0), (-u, 0), (u, 0), (2 * u, 0), (0, -2 * u), (0, -u), (0, u), (0, 2 * u))}
    for _ in range(int(_rev_s(tool) / h)):  # sample every step of a revolution
        for (vx, vz), out in dmp.items():  # a final step at velocity (−feed + vx, vz) from the same state
            a, b = copy.deepcopy(on), copy.deepcopy(off)
            xs, zs = x - feed * h + vx * h, cz + vz * h
            out.append(np.subtract(a.step(xs, zs, h), b.step(xs, zs, h))[[0, 2]])  # damping force (x, z), N
        x -= feed * h
        on.step(x, cz, h)
        off.step(x, cz, h)
    d = {v: np.array(o) for v, o in dmp.items()}
    for axis, (p1, m1, p2, m2) in ((0, ((u, 0), (-u, 0), (2 * u, 0), (-2 * u, 0))),
                                   (1, ((0, u), (0, -u), (0, 2 * u), (0, -2 * u)))):
        diff1 = d[p1][:, axis] - d[m1][:, axis]  # F(+u) − F(−u)
        diff2 = d[p2][:, axis] - d[m2][:, axis]
        assert np.all(diff2 <= 1e-9)
        assert np.all(diff1 <= 1e-9) and diff1.min() < -0.1  # opposes: more velocity, more force against it
        for v in (p1, m1, p2, m2):  # never pulls: the damping force points out of the material (+x, +z)
            assert d[v][:, axis].min() >= -1e-9, v


def test_flank_interference_pushes_out_only_beyond_the_clearance_angle():
    """The pick's flank touches the cut surface only when the drum moves into the material faster than the
    clearance angle allows (v_n > tan(clearance) · v_c): below that, and whenever the drum withdraws, the flank adds
    nothing; beyond it, it pushes the drum out of the cut."""
    tool = ToolParams(**IDEAL, **STEADY)
    mat = MaterialParams(**UNIFORM)
    on = _model(mat, tool, precut_depth=DEPTH)
    off = _model(replace(mat, flank_damping=0.0), tool, precut_depth=DEPTH)
    feed, h = 1.5e-3, 1e-3
    v_limit = mat.clearance_angle * R * _omega(tool)  # normal speed at which the flank meets the surface, m/s
    cz = TOP - DEPTH + R
    x = 1.0
    flank = {-0.6: [], 3.0: [], -3.0: []}  # drum z velocity in units of v_limit (− moves into the cut)
    for k in range(2 * int(_rev_s(tool) / h)):
        x -= feed * h
        on.step(x, cz, h)
        off.step(x, cz, h)
        if k < int(_rev_s(tool) / h) or k % 4:
            continue  # steady cut, then every 4th step of a revolution
        for vz, out in flank.items():
            a, b = copy.deepcopy(on), copy.deepcopy(off)
            xs, zs = x - feed * h, cz + vz * v_limit * h
            out.append(np.subtract(a.step(xs, zs, h), b.step(xs, zs, h))[[0, 2]])
    f = {vz: np.array(o) for vz, o in flank.items()}
    np.testing.assert_array_equal(f[-0.6], 0.0)  # within the clearance: no flank contact
    np.testing.assert_array_equal(f[3.0], 0.0)  # withdrawing: no flank contact
    assert np.all(f[-3.0][:, 1] >= 0.0) and f[-3.0][:, 1].max() > 100.0  # plunging too fast: pushed out (+z)


def test_implicit_contact_damping_only_slows_the_drum():
    """The damping is applied implicitly with the drum's apparent inverse mass A (the simulator sets it each tick;
    ≈ diag(0.19, 0.09) 1/kg for the mount-suspended grinder, so h·A·c of one engaged pick is of order 1 at h = 1 ms:
    the stiff regime). After the step the drum's kinetic energy ½ v⁺ᵀA⁻¹v⁺ (v⁺ = v + h·A·ΔF, ΔF the damping force) never
    exceeds that before and ΔF·v⁺ ≤ 0, however large the damping — a damper can stop the drum along the pick normals,
    not throw it back; for a heavy drum (small h·A·c) the implicit force equals the explicit one."""
    tool = ToolParams(**IDEAL, **STEADY)
    h, feed, vz = 1e-3, 1.5e-3, -2e-3  # the drum moves down into the cut at 2 mm/s while feeding
    cz = TOP - DEPTH + R
    v = np.array([-feed, vz])
    a_sim = np.array([0.19, 0.09])  # 1/kg (x, z)
    dfs = {}
    for c_pd, app in ((1e6, a_sim), (1e11, a_sim), (1e6, np.array([1e-4, 1e-4])), (1e6, np.zeros(2))):
        on = _model(MaterialParams(**UNIFORM, process_damping=c_pd), tool, precut_depth=DEPTH)
        off = _model(MaterialParams(**UNIFORM, process_damping=0.0), tool, precut_depth=DEPTH)
        x, k = 1.0, 0
        while k < _rev_s(tool) / h + 20 or on.engaged_picks == 0:  # steady cut, then to a step with a pick cutting
            x -= feed * h
            k += 1
            on.step(x, cz, h)
            off.step(x, cz, h)
        forces = []
        for g in (on, off):
            g._gs[_k.GS_APP_XX] = app[0]  # what the simulator sets each tick (J M⁻¹ Jᵀ, x–z block)
            g._gs[_k.GS_APP_ZZ] = app[1]
            g._gs[_k.GS_APP_XZ] = 0.0
            forces.append(np.array(g.step(x - feed * h, cz + vz * h, h))[[0, 2]])
        dfs[(c_pd, float(app[0]))] = (forces[0] - forces[1], app)  # the damping force (x, z), N
    for key in ((1e6, 0.19), (1e11, 0.19)):
        df, app = dfs[key]
        v_new = v + h * app * df
        assert np.sum(v_new**2 / app) <= np.sum(v**2 / app) * (1 + 1e-9), key
        assert df @ v_new <= 1e-12, key
        assert np.sum(v_new**2 / app) < 0.8 * np.sum(v**2 / app), key  # it bites: h·A·c is large
    np.testing.assert_allclose(dfs[(1e6, 1e-4)][0], dfs[(1e6, 0.0)][0], rtol=0.01)  # small h·A·c: explicit
    assert np.abs(dfs[(1e6, 0.19)][0]).max() < np.abs(dfs[(1e6, 0.0)][0]).max()  # stiff regime: less than explicit


def test_elastic_body_contact_pushes_out_of_uncut_material():
    """A drum put 6 mm into uncut material: before the picks clear it, the drum body (radius R − protrusion) meets it
    and is pushed out (+z, symmetric in x mid-block); once every pick has passed the stationary drum, nothing is left
    to cut or touch. The body's share is the difference to a drum whose body is out of reach (large protrusion): the
    picks cut the same either way."""
    cz = TOP + R - 0.006
    runs = []
    for protrusion in (0.004, 0.02):
        g = _model(tool=ToolParams(protrusion=protrusion))
        g.step(1.0, TOP + R + 0.01, 1e-3)
        g.step(1.0, cz, 1e-3)  # the plunge step (its huge velocity loads the body damping)
        f = np.array([g.step(1.0, cz, 1e-3) for _ in range(4)])  # at rest: elastic body force only
        runs.append((g, f))
    body = runs[0][1] - runs[1][1]
    assert np.all(body[:, 2] > 100.0)
    assert np.all(np.abs(body[:, 0]) < 0.05 * body[:, 2])
    assert np.all(runs[0][1][:, 2] > 0.0)  # the net force pushes out too
    g = runs[0][0]
    for _ in range(int(1.2 * _rev_s(ToolParams()) / 1e-3)):
        g.step(1.0, cz, 1e-3)
    v_rest = g.removed_volume
    rest = np.array([g.step(1.0, cz, 1e-3) for _ in range(300)])
    assert g.removed_volume == v_rest
    assert np.abs(rest[:, :3]).max() < 0.5  # (a residual ~0.03 N: the chord between cut columns lies above the arc)
    assert g.max_cut_depth() == pytest.approx(0.006 + max(g.tooth_radius) - R, abs=1e-5)


# ------------------------------------------------------------------------------------------- time stepping, random
def _plunge_and_traverse(h, seconds=4.0):
    """Default drum and block, no arm: a 2 mm/s plunge from 1 mm above the surface to 3 mm depth, then a 1.5 mm/s
    traverse; returns (wrenches every 10 ms averaged over the 10 ms, removed volume)."""
    g = _model(seed=4)
    n = int(round(seconds / h))
    per = int(round(0.01 / h))
    out = np.empty((n, 6))
    x, z = 1.0, TOP + R + 0.001
    for k in range(n):
        t = (k + 1) * h
        z = max(TOP + R + 0.001 - 2e-3 * t, TOP + R - 0.003)
        x = 1.0 - 1.5e-3 * max(t - 2.0, 0.0)
        out[k] = g.step(x, z, h)
    return out.reshape(-1, per, 6).mean(axis=1), g.removed_volume


def test_step_size_independence_of_forces_and_removal():
    """The forces are integrated over the arcs the picks sweep, in physical time: halving and quartering the physics
    step leaves the removed volume, the mean wrench and the 10 ms tick-averaged force history unchanged."""
    f1, v1 = _plunge_and_traverse(1e-3)
    f4, v4 = _plunge_and_traverse(0.25e-3)
    assert v1 > 0.0 and v4 == pytest.approx(v1, rel=0.01)
    m1, m4 = f1[250:].mean(axis=0), f4[250:].mean(axis=0)
    for c in (0, 2, 4):  # fx, fz, my
        assert m4[c] == pytest.approx(m1[c], rel=0.03), c
    rms = np.sqrt(np.mean(f1[250:, 0] ** 2))
    assert np.sqrt(np.mean((f4[250:, 0] - f1[250:, 0]) ** 2)) < 0.1 * rms  # the same 10 ms impulse history


def _vibrating_cut(h, drum_path, seconds=3.0):
    """Default drum, no process or flank damping, moving −x at 2 mm/s 6 mm deep with a 1.5 mm, 12 Hz vertical
    vibration (~0.11 m/s peak, the drum speeds of a chattering cut); the centre passed at each step start, as the
    simulator passes it. Returns the 10 ms tick-averaged |f| [N] after the first 0.5 s."""
    g = GrindingModel(0.6, 0.5, TOP, 0.1, drum_path=drum_path)
    cz0 = TOP - 0.006 + R
    g.reset(MaterialParams(process_damping=0.0, flank_damping=0.0), ToolParams(), seed=3, precut=(1.08, 1.0, cz0))
    n = int(round(seconds / h))
    out = np.empty((n, 6))
    for k in range(n):
        t = k * h
        out[k] = g.step(1.0 - 2e-3 * t, cz0 - 1.5e-3 * math.sin(2.0 * math.pi * 12.0 * t), h)
    return np.linalg.norm(out.reshape(-1, int(round(0.01 / h)), 6).mean(axis=1)[50:, :3], axis=1)


def test_a_linear_drum_path_resolves_a_vibrating_cut_at_the_default_step():
    """Holding the drum at its step-start centre lags the tip path by half a step (0.06 mm at 0.11 m/s, as much as a
    chip); moving it along its velocity within the step (``drum_path="linear"``) makes the 1 ms force history that of
    a 16× finer step to within 2 %, several times closer than the hold, and both converge to the same cut."""
    ref = {p: _vibrating_cut(62.5e-6, p) for p in DRUM_PATHS}
    err = {p: np.sqrt(np.mean((_vibrating_cut(1e-3, p) - ref[p]) ** 2)) / np.sqrt(np.mean(ref[p] ** 2))
           for p in DRUM_PATHS}
    assert err["linear"] < 0.02 and err["linear"] < err["hold"] / 3.0, err
    assert ref["linear"].mean() == pytest.approx(ref["hold"].mean(), rel=0.01)
    with pytest.raises(ValueError, match="drum_path"):
        GrindingModel(0.6, 0.5, TOP, 0.1, drum_path="spline")


def test_random_events_do_not_depend_on_the_physics_step():
    """Pass gains are drawn per (seed, pick, pass) and the drum-speed fluctuation lives on a fixed time grid: at h
    and h/2 every pick gets the same sequence of pass gains and the drum the same speed at common times."""
    runs = []
    for h in (1e-3, 0.5e-3):
        g = _model(tool=ToolParams(slip=0.0), seed=7, precut_depth=DEPTH)
        _, rec = _traverse(g, DEPTH, 1.5e-3, 3.0, h=h, record=lambda m: (m.gain.copy(), m.speed_ratio))
        every = int(round(1e-3 / h))
        gains = np.array([r[0] for r in rec])[every - 1::every]
        speed = np.array([r[1] for r in rec])[::every]  # the speed of a step is that at its start time
        runs.append((gains, speed))
    (g1, s1), (g2, s2) = runs
    np.testing.assert_allclose(s2, s1, rtol=1e-9)
    assert np.std(s1) > 0.002  # the fluctuation is on
    for k in range(g1.shape[1]):
        seqs = []
        for gk in (g1[:, k], g2[:, k]):
            v = gk[~np.isnan(gk)]
            seqs.append(v[np.r_[True, v[1:] != v[:-1]]])  # the gains of the pick's successive passes
        n = min(seqs[0].size, seqs[1].size)
        assert n >= 4 and abs(seqs[0].size - seqs[1].size) <= 1
        np.testing.assert_array_equal(seqs[0][:n], seqs[1][:n])
    all_gains = np.unique(g1[~np.isnan(g1)])
    assert all_gains.mean() == pytest.approx(1.0, abs=0.1)  # log-normal of mean 1
    assert all_gains.std() == pytest.approx(MaterialParams().pass_cov, rel=0.35)


def test_drum_speed_fluctuation_and_load_droop():
    """Idle drum: the speed fluctuates as an Ornstein-Uhlenbeck process (standard deviation speed_cov, correlation
    time speed_corr_s) about the nominal speed; cutting slows it by slip × drum torque / torque_ref."""
    tool = ToolParams(speed_cov=0.04, speed_corr_s=0.3)
    g = _model(tool=tool, seed=11)
    h = 5e-3
    n = int(150.0 / h)
    w = np.empty(n)
    for k in range(n):
        g.step(1.0, TOP + R + 0.01, h)
        w[k] = g.speed_ratio - 1.0
    assert w.std() == pytest.approx(tool.speed_cov, rel=0.2)
    lag = int(round(tool.speed_corr_s / h))
    rho = np.corrcoef(w[:-lag], w[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.12)
    # load droop (no fluctuation): the steady-cut speed deficit is the slip at the mean torque
    g = _model(tool=ToolParams(speed_cov=0.0, slip=0.05), precut_depth=DEPTH)
    f, ratio = _traverse(g, DEPTH, 1.5e-3, 3.0, record=lambda m: m.speed_ratio)
    ratio = np.array(ratio)[1000:]
    load = np.minimum(np.abs(f[999:-1, 4]) / ToolParams().torque_ref, 2.0)  # torque of the previous step
    assert 1.0 - ratio.mean() == pytest.approx(0.05 * load.mean(), rel=0.02)
    assert ratio.max() <= 1.0


# ------------------------------------------------------------------------------------------- reset, fields
def test_reset_restores_the_block_and_is_deterministic():
    g = _model(seed=5, precut_depth=DEPTH)
    pristine = g.height_map()
    a = _traverse(g, DEPTH, 1.5e-3, 3.0)
    assert not np.array_equal(g.height_map(), pristine)
    g.reset(MaterialParams(), ToolParams(), seed=5, precut=(1.08, 1.0, TOP - DEPTH + R))
    np.testing.assert_array_equal(g.height_map(), pristine)
    assert g.removed_volume > 0.0  # the pre-cut slot counts as removed
    b = _traverse(g, DEPTH, 1.5e-3, 3.0)
    np.testing.assert_array_equal(a, b)
    g.reset(MaterialParams(), ToolParams(), seed=6, precut=(1.08, 1.0, TOP - DEPTH + R))
    assert not np.array_equal(_traverse(g, DEPTH, 1.5e-3, 3.0), a)


def test_strength_field_statistics():
    s = strength_field(20000, 0.5e-3, 0.02, 0.15, np.random.default_rng(0))
    assert s.mean() == pytest.approx(1.0, abs=0.05)
    assert s.std() / s.mean() == pytest.approx(0.15, rel=0.3)
    # correlated: neighbouring cells nearly equal, far cells independent
    assert np.corrcoef(s[:-1], s[1:])[0, 1] > 0.95
    assert abs(np.corrcoef(s[:-400], s[400:])[0, 1]) < 0.3
    with pytest.raises(ValueError):
        strength_field(10, 0.0, 0.02, 0.1, np.random.default_rng(0))
