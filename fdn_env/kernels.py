"""Compiled (numba) kernels of the simulator's per-physics-step work: hydraulics, grinding, decimation, one tick.

The Python classes (:class:`fdn_env.hydraulics.HydraulicActuator`, :class:`fdn_env.grinding.GrindingModel`,
:class:`fdn_env.sensors.Decimator`) keep the public state; these kernels run the same arithmetic on packed float64
arrays so that one 10 ms control tick (10 physics steps including ``mj_step``) is a single compiled call.

Packed layouts (all float64):

* hydraulics ``hp`` (3, ``HP_N``) parameters and ``hs`` (3, ``HS_N``) state of J2–J4, columns ``HP_*`` / ``HS_*``;
* grinding ``gp`` (``GP_N``,) parameters, ``gs`` (``GS_N``,) state, ``teeth`` (``T_N``, n_teeth) per-tooth data,
  ``height`` / ``strength`` (n_x,) columns, ``rbuf`` (n,) pre-drawn ``random.Random.random()`` values consumed in
  the exact order of the reference implementation (so the draws are bitwise those of ``random.Random``);
* simulator ``ss`` (``SS_N``,) scalars (time, supply), ``ids`` (int64) MuJoCo indices, ``out`` (``OUT_N``,).

``mj_step`` is called from compiled code through its C entry point (:func:`mj_step_address`), with the raw
``mjModel*`` / ``mjData*`` addresses of the Python objects; :func:`substep_pre` / :func:`substep_post` are the
same tick split around a Python ``mujoco.mj_step`` call (the fallback when the entry point is not found).
All kernels are compiled with ``cache=True`` (first import in a fresh cache compiles them, a few seconds).
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["mj_step_address", "hydraulic_step", "seal_friction", "grinding_step", "surface_clearance", "tick",
           "substep_pre", "substep_post", "finish_tick"]

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
P_TANK = 0.3e6
P_MIN = 0.05e6
NV_MAGICCONST = 4 * math.exp(-0.5) / math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)

# hydraulics parameter columns
(HP_ROTARY, HP_SIGN, HP_AREA_A, HP_AREA_B, HP_KV, HP_DP_LIN, HP_SQRT_LIN, HP_BETA, HP_LEAK, HP_TAU, HP_DB,
 HP_RELIEF, HP_HOSE, HP_AB2, HP_TWO_AB, HP_A2B2, HP_Q0, HP_L_REF, HP_STROKE, HP_Q_NOMINAL, HP_COULOMB,
 HP_COULOMB_P, HP_BREAKAWAY, HP_STRIBECK_V) = range(24)
HP_N = 24
# hydraulics state columns
HS_PA, HS_PB, HS_SPOOL, HS_TORQUE, HS_ROD_V = range(5)
HS_N = 5
# grinding parameters
(GP_X0, GP_DX, GP_NX, GP_OMEGA, GP_WIDTH, GP_KC, GP_MC, GP_KTE, GP_KR, GP_KA, GP_FCAP, GP_ENG_TAU, GP_CHIP_RATE,
 GP_CHIP_DUR_LO, GP_CHIP_DUR_HI, GP_CHIP_AMP_LO, GP_CHIP_AMP_HI, GP_GAIN_MU, GP_GAIN_SIGMA, GP_FILTER_HZ,
 GP_RADIUS, GP_PROTRUSION, GP_STIFFNESS, GP_N_TEETH, GP_R_MAX, GP_LENGTH, GP_TOP, GP_SPEED_COV, GP_SPEED_TAU,
 GP_SLIP, GP_TORQUE_REF, GP_MISS_PROB, GP_MISS_GAIN, GP_LACING, GP_FRAG_MU, GP_FRAG_SIGMA) = range(36)
GP_N = 36
# grinding state
GS_ANGLE, GS_REMOVED, GS_POSE_SET, GS_POSE_X, GS_POSE_Z = range(5)
GS_LP1 = 5
GS_LP2 = 11
GS_WRENCH = 17
GS_RCURSOR = 23
GS_SPEED = 24  # Ornstein-Uhlenbeck relative drum-speed fluctuation, -
GS_SPEED_RATIO = 25  # last drum speed / nominal, -
GS_N = 26
# per-tooth rows
T_OFFSET, T_RADIUS, T_Y, T_LEAN, T_GAIN, T_CHIP_SMOOTH, T_CHIP_STEPS, T_CHIP_FACTOR, T_ENGAGED = range(9)
T_N = 9
# simulator scalars
SS_T_PHYS, SS_PS, SS_RIPPLE, SS_RIPPLE_HZ, SS_H, SS_HOLD_DISP, SS_MAX_QVEL = range(7)
SS_N = 7
# simulator indices
ID_GRINDER, ID_DRUM_SITE, ID_FT_SITE = range(3)
# tick outputs: filtered (18), true wrench base (6), dp true (6), contact, depth, diverged
OUT_Y = 0
OUT_TRUE = 18
OUT_DP = 24
OUT_CONTACT = 30
OUT_DEPTH = 31
OUT_DIVERGED = 32
OUT_N = 33

_BODY_ANGLES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25)


def mj_step_address() -> int:
    """Address of the C function ``mj_step`` in the loaded MuJoCo library, or 0 when it cannot be found."""
    import mujoco

    root = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        for path in sorted(glob.glob(os.path.join(root, pattern))):
            try:
                lib = ctypes.CDLL(path)
                return int(ctypes.cast(lib.mj_step, ctypes.c_void_p).value or 0)
            except (OSError, AttributeError):
                continue
    return 0


@intrinsic
def _call_mj_step(typingctx, fn, model, data):
    """Call ``void mj_step(const mjModel*, mjData*)`` at address ``fn`` (integers: addresses)."""
    if not all(isinstance(t, types.Integer) for t in (fn, model, data)):
        return None
    sig = types.void(fn, model, data)

    def codegen(context, builder, signature, args):
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i8p])
        fptr = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fptr, [builder.inttoptr(args[1], i8p), builder.inttoptr(args[2], i8p)])
        return context.get_dummy_value()

    return sig, codegen


# ---------------------------------------------------------------------------------------------- hydraulics
@njit(cache=True)
def _root(dp, dp_lin, sqrt_lin):
    if dp >= dp_lin:
        return math.sqrt(dp)
    if dp <= -dp_lin:
        return -math.sqrt(-dp)
    return dp / sqrt_lin


@njit(cache=True)
def _droot(dp, dp_lin, sqrt_lin):
    a = abs(dp)
    if a >= dp_lin:
        return 0.5 / math.sqrt(a)
    return 1.0 / sqrt_lin


@njit(cache=True)
def _moment_arm(p, q):
    if p[HP_ROTARY] != 0.0:
        return p[HP_SIGN] * p[HP_AREA_A]
    ang = p[HP_Q0] + p[HP_SIGN] * q
    return p[HP_SIGN] * p[HP_AB2] * math.sin(ang) / math.sqrt(p[HP_A2B2] - p[HP_TWO_AB] * math.cos(ang))


@njit(cache=True)
def hydraulic_step(p, s, command, q, qdot, p_supply, h):
    """One step of :meth:`HydraulicActuator.step` on a packed row ``p`` (HP_N,) / state ``s`` (HS_N,); τ [Nm]."""
    spool = s[HS_SPOOL] + (command - s[HS_SPOOL]) * (h / (p[HP_TAU] + h))
    s[HS_SPOOL] = spool
    xv = spool
    db = p[HP_DB]
    if xv > db:
        xe = (xv - db) / (1.0 - db)
    elif xv < -db:
        xe = (xv + db) / (1.0 - db)
    else:
        xe = 0.0
    pa = s[HS_PA]
    pb = s[HS_PB]
    kv = p[HP_KV]
    lin = p[HP_DP_LIN]
    sl = p[HP_SQRT_LIN]
    if xe >= 0.0:
        ka = kv * xe
        qa = ka * _root(p_supply - pa, lin, sl)
        ga = ka * _droot(p_supply - pa, lin, sl)
        qb = -ka * _root(pb - P_TANK, lin, sl)
        gb = ka * _droot(pb - P_TANK, lin, sl)
    else:
        ka = -kv * xe
        qa = -ka * _root(pa - P_TANK, lin, sl)
        ga = ka * _droot(pa - P_TANK, lin, sl)
        qb = ka * _root(p_supply - pb, lin, sl)
        gb = ka * _droot(p_supply - pb, lin, sl)
    rotary = p[HP_ROTARY] != 0.0
    sign = p[HP_SIGN]
    r = _moment_arm(p, q)
    v = sign * qdot if rotary else r * qdot
    s[HS_ROD_V] = v
    stroke = p[HP_STROKE]
    if rotary:
        y = sign * (q - p[HP_Q_NOMINAL]) + 0.5 * stroke
    else:
        y = math.sqrt(p[HP_A2B2] - p[HP_TWO_AB] * math.cos(p[HP_Q0] + sign * q)) - p[HP_L_REF]
    y = min(max(y, 0.0), stroke)
    area_a = p[HP_AREA_A]
    area_b = p[HP_AREA_B]
    va = p[HP_HOSE] + area_a * y
    vb = p[HP_HOSE] + area_b * (stroke - y)
    lk = p[HP_LEAK]
    leak = lk * (pa - pb)
    ca = p[HP_BETA] / va
    cb = p[HP_BETA] / vb
    pa += h * ca * (qa - area_a * v - leak) / (1.0 + h * ca * (ga + lk))
    pb += h * cb * (qb + area_b * v + leak) / (1.0 + h * cb * (gb + lk))
    relief = p[HP_RELIEF]
    pa = P_MIN if pa < P_MIN else (relief if pa > relief else pa)
    pb = P_MIN if pb < P_MIN else (relief if pb > relief else pb)
    s[HS_PA] = pa
    s[HS_PB] = pb
    if rotary:
        tau = sign * area_a * (pa - pb)
    else:
        tau = r * (area_a * pa - area_b * pb)
    s[HS_TORQUE] = tau
    return tau


@njit(cache=True)
def seal_friction(p, s, q, qdot):
    """:meth:`HydraulicActuator.seal_friction_torque` on a packed actuator, Nm."""
    load = p[HP_AREA_A] * s[HS_PA] + p[HP_AREA_B] * s[HS_PB]
    r = _moment_arm(p, q)
    rotary = p[HP_ROTARY] != 0.0
    v = qdot if rotary else r * qdot
    stribeck = 1.0 + (p[HP_BREAKAWAY] - 1.0) * math.exp(-((v / p[HP_STRIBECK_V]) ** 2))
    level = (p[HP_COULOMB] + p[HP_COULOMB_P] * load) * stribeck
    if rotary:
        return level
    return abs(r) * level


# ---------------------------------------------------------------------------------------------- grinding
@njit(cache=True)
def _rand(gs, rbuf):
    i = int(gs[GS_RCURSOR])
    if i >= rbuf.shape[0]:
        raise RuntimeError("fdn_env.kernels: the pre-drawn random buffer of the grinding model ran out")
    gs[GS_RCURSOR] = i + 1
    return rbuf[i]


@njit(cache=True)
def _lognormvariate(gs, rbuf, mu, sigma):
    """``random.Random.lognormvariate`` (Kinderman-Monahan normal) on the pre-drawn stream."""
    while True:
        u1 = _rand(gs, rbuf)
        u2 = 1.0 - _rand(gs, rbuf)
        z = NV_MAGICCONST * (u1 - 0.5) / u2
        zz = z * z / 4.0
        if zz <= -math.log(u2):
            break
    return math.exp(mu + z * sigma)


@njit(cache=True)
def _strength_at(gp, strength, x):
    i = int((x - gp[GP_X0]) / gp[GP_DX])
    if 0 <= i < strength.shape[0]:
        return strength[i]
    return 0.0


@njit(cache=True)
def grinding_step(gp, gs, teeth, height, strength, rbuf, cx, cz, h):
    """One step of :meth:`GrindingModel.step` (drum centre (cx, cz) [m], step h [s]); the wrench is in
    ``gs[GS_WRENCH:GS_WRENCH + 6]`` (force [N], moment about the drum centre [Nm], base frame)."""
    body_cx = cx
    body_cz = cz
    if gs[GS_POSE_SET] == 0.0:
        gs[GS_POSE_SET] = 1.0
        gs[GS_POSE_X] = cx
        gs[GS_POSE_Z] = cz
    else:
        beta = h / (h + gp[GP_ENG_TAU])
        gs[GS_POSE_X] += beta * (cx - gs[GS_POSE_X])
        gs[GS_POSE_Z] += beta * (cz - gs[GS_POSE_Z])
    cx = gs[GS_POSE_X]
    cz = gs[GS_POSE_Z]
    dx = gp[GP_DX]
    x0 = gp[GP_X0]
    nx = height.shape[0]
    # hydraulic drum motor: load-dependent slip (speed droop with the last drum torque) + OU speed fluctuation
    w = gs[GS_SPEED]
    load = abs(gs[GS_WRENCH + 4]) / gp[GP_TORQUE_REF]
    if load > 2.0:
        load = 2.0
    ratio = 1.0 + w - gp[GP_SLIP] * load
    if ratio < 0.2:
        ratio = 0.2
    gs[GS_SPEED_RATIO] = ratio
    da = gp[GP_OMEGA] * h * ratio
    tau = gp[GP_SPEED_TAU]
    xi = SQRT3 * (2.0 * _rand(gs, rbuf) - 1.0)  # unit-variance uniform innovation
    gs[GS_SPEED] = w - w * h / tau + gp[GP_SPEED_COV] * math.sqrt(2.0 * h / tau) * xi
    a_prev_base = gs[GS_ANGLE]
    angle = a_prev_base + da
    if angle > math.pi:
        angle -= TWO_PI
    gs[GS_ANGLE] = angle
    b = gp[GP_WIDTH]
    kc = gp[GP_KC]
    mc = gp[GP_MC]
    kte = gp[GP_KTE]
    kr = gp[GP_KR]
    ka = gp[GP_KA]
    fcap = gp[GP_FCAP]
    lace = gp[GP_N_TEETH] / gp[GP_LACING]  # λ = n / lacing: per-pick chip / slot-mean chip (kerf b / λ)
    fx = fy = fz = mx = my = mz = 0.0
    inv_dx = 1.0 / dx
    for k in range(teeth.shape[1]):
        a0 = a_prev_base + teeth[T_OFFSET, k]
        a0 = (a0 + math.pi) % TWO_PI - math.pi
        a1 = a0 + da
        if a1 <= -HALF_PI or a0 >= HALF_PI:
            continue
        if a0 < -HALF_PI:  # the tooth enters the lower half: a new pass
            g_pass = _lognormvariate(gs, rbuf, gp[GP_GAIN_MU], gp[GP_GAIN_SIGMA])
            if _rand(gs, rbuf) < gp[GP_MISS_PROB]:  # missed engagement: the pick slides over crushed material
                g_pass *= gp[GP_MISS_GAIN]
            teeth[T_GAIN, k] = g_pass
            teeth[T_CHIP_STEPS, k] = 0.0  # a fresh chip at the start of the pass
            a0 = -HALF_PI
        if a1 > HALF_PI:
            a1 = HALF_PI
        rk = teeth[T_RADIUS, k]
        x_hi = cx - rk * math.sin(a0)
        x_lo = cx - rk * math.sin(a1)
        i_lo = int(math.ceil((x_lo - x0) * inv_dx))
        i_hi = int(math.floor((x_hi - x0) * inv_dx))
        if i_lo < 0:
            i_lo = 0
        if i_hi > nx - 1:
            i_hi = nx - 1
        area = 0.0
        wsum = 0.0
        r2 = rk * rk
        for i in range(i_lo, i_hi + 1):
            d = x0 + i * dx - cx
            zt = cz - math.sqrt(r2 - d * d) if d * d < r2 else cz
            hh = height[i] - zt
            if hh > 0.0:
                height[i] = zt
                area += hh
                wsum += hh * strength[i]
        if area > 0.0:
            teeth[T_ENGAGED, k] = 6.0
            s_eff = wsum / area
            area *= dx
            arc = rk * (a1 - a0)
            chip = area / arc
            cs = teeth[T_CHIP_SMOOTH, k]
            cs += 0.3 * (chip - cs)
            teeth[T_CHIP_SMOOTH, k] = cs
            gs[GS_REMOVED] += area * b
            if teeth[T_CHIP_STEPS, k] <= 0.0:  # the previous chip fragment broke off: a new one starts
                lo = gp[GP_CHIP_DUR_LO]
                hi = gp[GP_CHIP_DUR_HI]
                dur = lo + (hi - lo) * _rand(gs, rbuf)
                teeth[T_CHIP_STEPS, k] = max(1, int(dur / h))
                frag = _lognormvariate(gs, rbuf, gp[GP_FRAG_MU], gp[GP_FRAG_SIGMA])
                if _rand(gs, rbuf) < gp[GP_CHIP_RATE]:  # brittle breakout of a large chunk
                    alo = gp[GP_CHIP_AMP_LO]
                    ahi = gp[GP_CHIP_AMP_HI]
                    frag *= alo + (ahi - alo) * _rand(gs, rbuf)
                teeth[T_CHIP_FACTOR, k] = frag
            ce = cs if cs > 2e-6 else 2e-6
            ft = s_eff * b * (kc * chip * (ce * lace * 1e3) ** (-mc) + kte / lace)
        elif teeth[T_ENGAGED, k] > 0.0:
            teeth[T_ENGAGED, k] -= 1.0
            s_eff = _strength_at(gp, strength, cx)
            ft = s_eff * b * kte / lace
        else:
            continue
        if teeth[T_CHIP_STEPS, k] > 0.0:
            teeth[T_CHIP_STEPS, k] -= 1.0
            ft *= teeth[T_CHIP_FACTOR, k]
        ft *= teeth[T_GAIN, k]
        cap = fcap * s_eff if s_eff > 0.0 else fcap
        ft = cap * math.tanh(ft / cap)
        am = 0.5 * (a0 + a1)
        ca = math.cos(am)
        sa = math.sin(am)
        fr = kr * ft
        fxk = ft * ca + fr * sa
        fzk = -ft * sa + fr * ca
        fyk = ka * ft * teeth[T_LEAN, k]
        rx = -rk * sa
        rz = -rk * ca
        ry = teeth[T_Y, k]
        fx += fxk
        fy += fyk
        fz += fzk
        mx += ry * fzk - rz * fyk
        my += rz * fxk - rx * fzk
        mz += rx * fyk - ry * fxk
    # elastic contact of the drum body with uncut material
    rb = gp[GP_RADIUS] - gp[GP_PROTRUSION]
    kb = gp[GP_STIFFNESS] * b * rb * 0.25
    fex = fez = 0.0
    for a in _BODY_ANGLES:
        x = body_cx - rb * math.sin(a)
        i = int((x - x0) / dx)
        if 0 <= i < nx:
            pen = height[i] - (body_cz - rb * math.cos(a))
            if pen > 0.0:
                f = kb * pen * strength[i]
                fex += f * math.sin(a)
                fez += f * math.cos(a)
    fx += fex
    fz += fez
    alpha = h / (h + 1.0 / (TWO_PI * gp[GP_FILTER_HZ] * 1.554))
    _lowpass(gs, 0, fx, alpha)
    _lowpass(gs, 1, fy, alpha)
    _lowpass(gs, 2, fz, alpha)
    _lowpass(gs, 3, mx, alpha)
    _lowpass(gs, 4, my, alpha)
    _lowpass(gs, 5, mz, alpha)


@njit(cache=True)
def _lowpass(gs, j, raw, alpha):
    gs[GS_LP1 + j] += alpha * (raw - gs[GS_LP1 + j])
    gs[GS_LP2 + j] += alpha * (gs[GS_LP1 + j] - gs[GS_LP2 + j])
    gs[GS_WRENCH + j] = gs[GS_LP2 + j]


@njit(cache=True)
def surface_clearance(gp, height, cx, cz):
    """:meth:`GrindingModel.surface_clearance`: smallest vertical gap [m] drum circle – material (inf off block)."""
    r = gp[GP_R_MAX]
    x0 = gp[GP_X0]
    dx = gp[GP_DX]
    nx = height.shape[0]
    i0 = max(int(math.ceil((cx - r - x0) / dx)), 0)
    i1 = min(int(math.floor((cx + r - x0) / dx)), nx - 1)
    if i1 < i0:
        return math.inf
    best = math.inf
    for i in range(i0, i1 + 1):
        x = x0 + dx * i - cx
        zc = cz - math.sqrt(max(r * r - x * x, 0.0))
        g = zc - height[i]
        if g < best:
            best = g
    return best


# ---------------------------------------------------------------------------------------------- simulator tick
@njit(cache=True)
def substep_pre(k, u, ss, ids, hp, hs, gp, gs, teeth, height, strength, rbuf, qpos, qvel, qfrc, xfrc,
                site_xpos, xipos):
    """Physics step ``k`` of a tick before ``mj_step``: hydraulic torques → ``qfrc``, cutting wrench → ``xfrc``."""
    h = ss[SS_H]
    ps = ss[SS_PS]
    if ss[SS_RIPPLE] != 0.0:
        ps = ss[SS_PS] * (1.0 + ss[SS_RIPPLE] * math.sin(2.0 * math.pi * ss[SS_RIPPLE_HZ] * ss[SS_T_PHYS]))
    t2 = hydraulic_step(hp[0], hs[0], u[0], qpos[1], qvel[1], ps, h)
    t3 = hydraulic_step(hp[1], hs[1], u[1], qpos[2], qvel[2], ps, h)
    t4 = hydraulic_step(hp[2], hs[2], u[2], qpos[3], qvel[3], ps, h)
    qfrc[1] = t2
    qfrc[2] = t3
    qfrc[3] = t4
    gid = ids[ID_GRINDER]
    sid = ids[ID_DRUM_SITE]
    c0 = site_xpos[sid, 0]
    c1 = site_xpos[sid, 1]
    c2 = site_xpos[sid, 2]
    grinding_step(gp, gs, teeth, height, strength, rbuf, c0, c2, h)
    fx = gs[GS_WRENCH]
    fy = gs[GS_WRENCH + 1]
    fz = gs[GS_WRENCH + 2]
    mx = gs[GS_WRENCH + 3]
    my = gs[GS_WRENCH + 4]
    mz = gs[GS_WRENCH + 5]
    rx = c0 - xipos[gid, 0]
    ry = c1 - xipos[gid, 1]
    rz = c2 - xipos[gid, 2]
    xfrc[gid, 0] = fx
    xfrc[gid, 1] = fy
    xfrc[gid, 2] = fz
    xfrc[gid, 3] = mx + ry * fz - rz * fy
    xfrc[gid, 4] = my + rz * fx - rx * fz
    xfrc[gid, 5] = mz + rx * fy - ry * fx


@njit(cache=True)
def substep_post(k, n_sub, ss, hs, gs, sensordata, act_force, buf):
    """Physics step ``k`` after ``mj_step``: advance time, write the 1 kHz row of the decimator history."""
    ss[SS_T_PHYS] += ss[SS_H]
    row = buf[n_sub + k]
    for j in range(6):
        row[j] = sensordata[j]
    for j in range(3):
        row[6 + j] = hs[j, HS_PA] - hs[j, HS_PB]
        row[9 + j] = act_force[j]
    for j in range(6):
        row[12 + j] = gs[GS_WRENCH + j]


@njit(cache=True)
def finish_tick(n_sub, ss, ids, hp, hs, gp, height, taps, buf, qpos, qvel, site_xpos, frictionloss, out):
    """End of a tick: decimate (``taps @ buf``, shift), seal friction → ``frictionloss``, the SimStep truths and
    the divergence flag → ``out`` (OUT_N,)."""
    nt = buf.shape[0]
    nc = buf.shape[1]
    for c in range(nc):
        acc = 0.0
        for r in range(nt):
            acc += taps[r] * buf[r, c]
        out[OUT_Y + c] = acc
    for r in range(n_sub):
        for c in range(nc):
            buf[r, c] = buf[n_sub + r, c]
    for j in range(3):
        frictionloss[1 + j] = seal_friction(hp[j], hs[j], qpos[1 + j], qvel[1 + j])
    # true wrench at the sensor (reaction, base frame, about the sensor origin)
    fsid = ids[ID_FT_SITE]
    dsid = ids[ID_DRUM_SITE]
    d0 = site_xpos[dsid, 0] - site_xpos[fsid, 0]
    d1 = site_xpos[dsid, 1] - site_xpos[fsid, 1]
    d2 = site_xpos[dsid, 2] - site_xpos[fsid, 2]
    f0 = out[OUT_Y + 12]
    f1 = out[OUT_Y + 13]
    f2 = out[OUT_Y + 14]
    out[OUT_TRUE + 0] = -f0
    out[OUT_TRUE + 1] = -f1
    out[OUT_TRUE + 2] = -f2
    out[OUT_TRUE + 3] = -(out[OUT_Y + 15] + (d1 * f2 - d2 * f1))
    out[OUT_TRUE + 4] = -(out[OUT_Y + 16] + (d2 * f0 - d0 * f2))
    out[OUT_TRUE + 5] = -(out[OUT_Y + 17] + (d0 * f1 - d1 * f0))
    hd = ss[SS_HOLD_DISP]
    out[OUT_DP + 0] = out[OUT_Y + 9] / hd
    out[OUT_DP + 1] = out[OUT_Y + 6]
    out[OUT_DP + 2] = out[OUT_Y + 7]
    out[OUT_DP + 3] = out[OUT_Y + 8]
    out[OUT_DP + 4] = out[OUT_Y + 10] / hd
    out[OUT_DP + 5] = out[OUT_Y + 11] / hd
    cx = site_xpos[dsid, 0]
    cz = site_xpos[dsid, 2]
    out[OUT_CONTACT] = 1.0 if surface_clearance(gp, height, cx, cz) < 0.1e-3 else 0.0
    if gp[GP_X0] <= cx <= gp[GP_X0] + gp[GP_LENGTH]:
        out[OUT_DEPTH] = max(0.0, gp[GP_TOP] - (cz - gp[GP_RADIUS]))
    else:
        out[OUT_DEPTH] = 0.0
    bad = False
    for j in range(qpos.shape[0]):
        if not math.isfinite(qpos[j]):
            bad = True
    vmax = 0.0
    for j in range(qvel.shape[0]):
        if not math.isfinite(qvel[j]):
            bad = True
        else:
            vmax = max(vmax, abs(qvel[j]))
    if vmax > ss[SS_MAX_QVEL]:
        bad = True
    for j in range(3):
        if not (math.isfinite(hs[j, HS_PA]) and math.isfinite(hs[j, HS_PB])):
            bad = True
    for c in range(nc):
        if not math.isfinite(out[OUT_Y + c]):
            bad = True
    out[OUT_DIVERGED] = 1.0 if bad else 0.0


@njit(cache=True)
def tick(fn, m_addr, d_addr, n_sub, u, ss, ids, hp, hs, gp, gs, teeth, height, strength, rbuf, taps, buf,
         qpos, qvel, qfrc, xfrc, site_xpos, xipos, sensordata, act_force, frictionloss, out):
    """One control tick: ``n_sub`` × (:func:`substep_pre`, ``mj_step`` at address ``fn``, :func:`substep_post`),
    then :func:`finish_tick`."""
    for k in range(n_sub):
        substep_pre(k, u, ss, ids, hp, hs, gp, gs, teeth, height, strength, rbuf, qpos, qvel, qfrc, xfrc,
                    site_xpos, xipos)
        _call_mj_step(fn, m_addr, d_addr)
        substep_post(k, n_sub, ss, hs, gs, sensordata, act_force, buf)
    finish_tick(n_sub, ss, ids, hp, hs, gp, height, taps, buf, qpos, qvel, site_xpos, frictionloss, out)


# ---------------------------------------------------------------------------------------------- valve mapping
# valve-mapping parameters/state ``vm``
(VM_L2, VM_L3, VM_TL, VM_LAM2, VM_MAX_REF_ERR, VM_POS_GAIN, VM_VEL_GAIN, VM_DT) = range(8)
VM_QREF = 8
VM_GAIN = 11
VM_DB = 14
VM_N = 17


@njit(cache=True, error_model="numpy")
def valve_mapping(vm, v0, v1, pitch_rate, ik_active, qpos, qvel, out):
    """:meth:`GrindingSimulator.tool_velocity_to_valve` core: DLS IK + P(I) joint loop → ``out`` (3,) valves,
    updates the joint reference ``vm[VM_QREF:VM_QREF + 3]``."""
    q0 = qpos[1]
    q1 = qpos[2]
    q2 = qpos[3]
    if not ik_active:
        vm[VM_QREF] = q0
        vm[VM_QREF + 1] = q1
        vm[VM_QREF + 2] = q2
    l2 = vm[VM_L2]
    l3 = vm[VM_L3]
    tl = vm[VM_TL]
    s2 = math.sin(q0)
    c2 = math.cos(q0)
    s23 = math.sin(q0 + q1)
    c23 = math.cos(q0 + q1)
    th = q0 + q1 + q2
    st = math.sin(th)
    ct = math.cos(th)
    # Jacobian rows of (x, z, pitch) w.r.t. (q2, q3, q4) (``arm_model.planar_jacobian``)
    j00 = -l2 * s2 - l3 * s23 - tl * ct
    j01 = -l3 * s23 - tl * ct
    j02 = -tl * ct
    j10 = -l2 * c2 - l3 * c23 + tl * st
    j11 = -l3 * c23 + tl * st
    j12 = tl * st
    lam2 = vm[VM_LAM2]
    # damped least squares: x = (J J^T + λ² I)^-1 target, qd_des = J^T x
    a00 = j00 * j00 + j01 * j01 + j02 * j02 + lam2
    a01 = j00 * j10 + j01 * j11 + j02 * j12
    a02 = j00 + j01 + j02
    a11 = j10 * j10 + j11 * j11 + j12 * j12 + lam2
    a12 = j10 + j11 + j12
    a22 = 3.0 + lam2
    x0, x1, x2 = _solve3(a00, a01, a02, a01, a11, a12, a02, a12, a22, v0, v1, pitch_rate)
    qd_des = (j00 * x0 + j10 * x1 + x2, j01 * x0 + j11 * x1 + x2, j02 * x0 + j12 * x1 + x2)
    over = 0.0
    for i in range(3):
        limit = 0.8 * abs(vm[VM_GAIN + i]) * (1.0 - vm[VM_DB + i])
        over = max(over, abs(qd_des[i]) / limit)
    if over > 1.0:
        qd_des = (qd_des[0] / over, qd_des[1] / over, qd_des[2] / over)
    mre = vm[VM_MAX_REF_ERR]
    dt = vm[VM_DT]
    pg = vm[VM_POS_GAIN]
    vg = vm[VM_VEL_GAIN]
    for i in range(3):
        qi = qpos[1 + i]
        ref = vm[VM_QREF + i] + qd_des[i] * dt
        err = min(max(ref - qi, -mre), mre)
        vm[VM_QREF + i] = qi + err
        gain = vm[VM_GAIN + i]
        u = qd_des[i] / gain + pg * err / gain + vg * (qd_des[i] - qvel[1 + i]) / gain
        db = vm[VM_DB + i]
        if abs(u) > 1e-4:
            u = (1.0 if u > 0.0 else -1.0) * db + u * (1.0 - db)
        else:
            u = 0.0
        out[i] = min(max(u, -1.0), 1.0)


@njit(cache=True, error_model="numpy")
def _solve3(a00, a01, a02, a10, a11, a12, a20, a21, a22, b0, b1, b2):
    """Solve a 3×3 linear system by Gaussian elimination with partial pivoting (rows given as scalars)."""
    r0 = (a00, a01, a02, b0)
    r1 = (a10, a11, a12, b1)
    r2 = (a20, a21, a22, b2)
    if abs(r1[0]) > abs(r0[0]) and abs(r1[0]) >= abs(r2[0]):
        r0, r1 = r1, r0
    elif abs(r2[0]) > abs(r0[0]):
        r0, r2 = r2, r0
    f1 = r1[0] / r0[0]
    f2 = r2[0] / r0[0]
    r1 = (0.0, r1[1] - f1 * r0[1], r1[2] - f1 * r0[2], r1[3] - f1 * r0[3])
    r2 = (0.0, r2[1] - f2 * r0[1], r2[2] - f2 * r0[2], r2[3] - f2 * r0[3])
    if abs(r2[1]) > abs(r1[1]):
        r1, r2 = r2, r1
    f = r2[1] / r1[1]
    r22 = r2[2] - f * r1[2]
    r23 = r2[3] - f * r1[3]
    x2 = r23 / r22
    x1 = (r1[3] - r1[2] * x2) / r1[1]
    x0 = (r0[3] - r0[1] * x1 - r0[2] * x2) / r0[0]
    return x0, x1, x2


# ---------------------------------------------------------------------------------------------- sensors
@njit(cache=True)
def sensor_readings(qpos, enc_offset, enc_res, dp_true, dp_offset, dp_std, dp_lsb, ft_true, ft_bias, ft_drift,
                    ft_fs, drift_std, noise_frac, z, q_out, dp_out, ft_out, line_c, line_x, ripple_pa, ripple_wt,
                    ripple_phase):
    """:class:`SensorSuite` encoders + pressures + force_torque of one tick from the standard normals ``z`` (18,):
    Δp noise, F/T drift increments, F/T noise (in that order, as the Python methods draw them).

    The Δp chain: hydraulic line (``line_c`` (n, 6) ZOH coefficients, state ``line_x`` (n, 2) updated in place),
    then offset + aliased supply ripple ``ripple_pa * sin(ripple_wt + ripple_phase)`` + white noise, quantised."""
    for i in range(q_out.shape[0]):
        q_out[i] = np.round((qpos[i] + enc_offset[i]) / enc_res) * enc_res
    n = dp_out.shape[0]
    for i in range(n):
        u = dp_true[i]
        x0 = line_x[i, 0]
        x1 = line_x[i, 1]
        y0 = line_c[i, 0] * x0 + line_c[i, 1] * x1 + line_c[i, 4] * u
        y1 = line_c[i, 2] * x0 + line_c[i, 3] * x1 + line_c[i, 5] * u
        line_x[i, 0] = y0
        line_x[i, 1] = y1
        ripple = ripple_pa * np.sin(ripple_wt + ripple_phase[i])
        noisy = y0 + dp_offset[i] + ripple + (0.0 + dp_std * z[i])
        dp_out[i] = np.round(noisy / dp_lsb) * dp_lsb
    for i in range(6):
        ft_drift[i] += (0.0 + drift_std * z[n + i]) * ft_fs[i]
    for i in range(6):
        ft_out[i] = ft_true[i] + ft_bias[i] + ft_drift[i] + (0.0 + noise_frac * z[n + 6 + i]) * ft_fs[i]
