"""Compiled (numba) kernels of the simulator's per-physics-step work: hydraulics, grinding, sensors, one tick.

This is the one implementation of the simulator's physics (the Python classes in ``hydraulics.py``,
``grinding.py`` and ``sensors.py`` hold parameters and state and call these kernels); one 10 ms control tick
(``n_sub`` physics steps including ``mj_step``) is a single compiled call.

Packed layouts (all float64):

* hydraulics ``hp`` (3, ``HP_N``) parameters and ``hs`` (3, ``HS_N``) state of J2–J4, columns ``HP_*`` / ``HS_*``;
* grinding ``gp`` (``GP_N``,) parameters, ``gs`` (``GS_N``,) state, ``teeth`` (``T_N``, n_teeth) per-pick data,
  ``height`` / ``strength`` (n_strips, n_x) surface heights and strength factors of the drum's kerf strips;
* simulator ``ss`` (``SS_N``,) scalars (time, supply), ``ids`` (int64) MuJoCo indices, ``out`` (``OUT_N``,),
  the decimation filter ``sos`` (n_sec, 6) with state ``zf`` (18, n_sec, 2) and the Δp transducer state ``xdp`` (3,).

Random events (per-pass force gains, drum-speed fluctuation) use counter-based draws (:func:`event_uniform`):
an event's random number is a hash of (seed, stream, event index), so it does not depend on the physics step.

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
           "substep_pre", "substep_post", "finish_tick", "event_uniform", "event_normal", "sensor_readings"]

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
P_TANK = 0.3e6
P_MIN = 0.05e6

# hydraulics parameter columns
(HP_ROTARY, HP_SIGN, HP_AREA_A, HP_AREA_B, HP_KV, HP_DP_LIN, HP_SQRT_LIN, HP_BETA, HP_LEAK, HP_TAU, HP_DB,
 HP_RELIEF, HP_HOSE, HP_AB2, HP_TWO_AB, HP_A2B2, HP_Q0, HP_L_REF, HP_STROKE, HP_Q_NOMINAL, HP_COULOMB,
 HP_COULOMB_P, HP_BREAKAWAY, HP_STRIBECK_V) = range(24)
HP_N = 24
# hydraulics state columns
HS_PA, HS_PB, HS_SPOOL, HS_TORQUE, HS_ROD_V, HS_QA, HS_QB = range(7)  # QA/QB: valve flow into each chamber, m³/s
HS_N = 7
# grinding parameters
(GP_X0, GP_DX, GP_NX, GP_OMEGA, GP_WIDTH, GP_KC, GP_MC, GP_KTE, GP_KR, GP_KA, GP_H_EDGE, GP_PD, GP_N_STRIPS,
 GP_RADIUS, GP_PROTRUSION, GP_STIFFNESS, GP_BODY_DAMPING, GP_N_TEETH, GP_R_MAX, GP_LENGTH, GP_TOP, GP_SPEED_COV,
 GP_SPEED_TAU, GP_SLIP, GP_TORQUE_REF, GP_GAIN_MU, GP_GAIN_SIGMA, GP_SEED, GP_SPEED_GRID, GP_FLANK, GP_CLEARANCE,
 GP_DRUM_PATH) = range(32)
GP_N = 32
# grinding state
GS_ANGLE, GS_REMOVED, GS_POSE_SET, GS_POSE_X, GS_POSE_Z = range(5)
GS_WRENCH = 5  # (6,) last step-averaged wrench on the drum: force [N], moment about the drum centre [Nm], base
GS_T = 11  # time since reset, s
GS_SPEED_K = 12  # index of the speed-fluctuation grid interval the time lies in
GS_SPEED_W0 = 13  # OU drum-speed fluctuation at grid node k and k + 1, -
GS_SPEED_W1 = 14
GS_SPEED_RATIO = 15  # last drum speed / nominal, -
GS_VX = 16  # drum-centre velocity (finite difference of the last two steps), m/s
GS_VZ = 17
GS_ENGAGED = 18  # picks cutting in the last step
GS_APP_XX, GS_APP_XZ, GS_APP_ZZ = 19, 20, 21  # drum-centre apparent inverse mass (x–z), 1/kg
GS_N = 22
# per-tooth rows
(T_OFFSET, T_RADIUS, T_Y, T_STRIP, T_LEAN, T_GAIN, T_PASS, T_LAST_I, T_LAST_PRE) = range(9)
T_N = 9
# simulator scalars
SS_T_PHYS, SS_PS, SS_RIPPLE, SS_RIPPLE_HZ, SS_H, SS_HOLD_DISP, SS_MAX_QVEL, SS_DP_ALPHA = range(8)
SS_PB_COEF = 8  # (3,) actuation signal u = p_A - c p_B per hydraulic joint: c = 1 (Δp) or A_B / A_A (load pressure)
SS_DRUM_CURRENT = 11  # 1: the cut takes the drum centre at the step's own pose (site_xpos + h·J·q̇), 0: as read
SS_N = 12
# simulator indices
ID_GRINDER, ID_DRUM_SITE, ID_FT_SITE = range(3)
# tick outputs: filtered (18), true wrench base (6), dp true (6), contact, depth, diverged
OUT_Y = 0
OUT_TRUE = 18
OUT_DP = 24
OUT_CONTACT = 30
OUT_DEPTH = 31
OUT_DIVERGED = 32
OUT_DRUM = 33  # (3,) the drum centre at the tick's end, base frame, m (the pose the cut took: SS_DRUM_CURRENT)
OUT_N = 36

_N_BODY = 11  # drum-body contact samples over the lower arc |a| <= 1.25 rad
# their angles' sines and cosines (constant: computed once, not in every physics step)
_BODY_SIN = np.array([math.sin(-1.25 + 2.5 * q / (_N_BODY - 1)) for q in range(_N_BODY)])
_BODY_COS = np.array([math.cos(-1.25 + 2.5 * q / (_N_BODY - 1)) for q in range(_N_BODY)])
_N_ACC = 11  # per-sample accumulator: wrench (6), contact damping matrix (3), damping offset (2)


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
    """Advance one valve + actuator by ``h`` [s]: packed parameters ``p`` (HP_N,), state ``s`` (HS_N,), valve
    ``command`` in [-1, 1], joint state ``q`` [rad], ``qdot`` [rad/s], supply pressure [Pa]; returns τ [Nm].

    Spool lag (implicit Euler), dead band, turbulent orifice flow with a laminar patch, chamber continuity with a
    linearised implicit step on the orifice/leakage conductance (stable for any opening), relief and cavitation
    clamps, force ``A_A p_A - A_B p_B`` times the linkage moment arm (rotary: ``D (p_A - p_B)``)."""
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
    dpa = h * ca * (qa - area_a * v - leak) / (1.0 + h * ca * (ga + lk))
    dpb = h * cb * (qb + area_b * v + leak) / (1.0 + h * cb * (gb + lk))
    # the valve flows the implicit step used (orifice flow linearised at the end-of-step pressures)
    s[HS_QA] = qa - ga * dpa
    s[HS_QB] = qb - gb * dpb
    pa += dpa
    pb += dpb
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


# ---------------------------------------------------------------------------------------------- random events
@njit(cache=True)
def _mix64(x):
    """SplitMix64 finaliser (a bijective avalanche hash of a uint64)."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@njit(cache=True)
def event_uniform(seed, stream, index):
    """Uniform in (0, 1) for event ``index`` (int >= -2**40) of ``stream`` (int >= 0) under ``seed`` (int >= 0).

    Counter-based (a hash of the three integers): an event's draw does not depend on when, or in which order with
    other events, it is evaluated — so the physics step size does not change which random number an event gets.
    """
    x = _mix64(np.uint64(seed) + np.uint64(0x9E3779B97F4A7C15))
    x = _mix64(x ^ (np.uint64(stream) * np.uint64(0xD1B54A32D192ED03)))
    x = _mix64(x ^ np.uint64(index + 2**40))
    return ((x >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740994.0)


@njit(cache=True)
def event_normal(seed, stream, index):
    """Standard normal for event ``index`` of ``stream`` (Box–Muller on two counter-based uniforms)."""
    u1 = event_uniform(seed, stream, 2 * index)
    u2 = event_uniform(seed, stream, 2 * index + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


# ---------------------------------------------------------------------------------------------- grinding
@njit(cache=True)
def _pass_gain(gp, k, m):
    """Log-normal (mean 1) force gain of pass ``m`` of pick ``k`` (material heterogeneity between passes)."""
    z = event_normal(int(gp[GP_SEED]), 1 + k, m)
    return math.exp(gp[GP_GAIN_MU] + gp[GP_GAIN_SIGMA] * z)


@njit(cache=True)
def _speed_fluctuation(gp, gs, t):
    """Relative drum-speed fluctuation at time ``t`` [s]: an Ornstein-Uhlenbeck process sampled exactly on a fixed
    time grid (``GP_SPEED_GRID`` s) from counter-based normals, linearly interpolated (independent of the step)."""
    dg = gp[GP_SPEED_GRID]
    phi = math.exp(-dg / gp[GP_SPEED_TAU])
    innov = gp[GP_SPEED_COV] * math.sqrt(1.0 - phi * phi)
    seed = int(gp[GP_SEED])
    k = int(gs[GS_SPEED_K])
    while t >= (k + 1) * dg:
        k += 1
        gs[GS_SPEED_W0] = gs[GS_SPEED_W1]
        gs[GS_SPEED_W1] = phi * gs[GS_SPEED_W1] + innov * event_normal(seed, 0, k + 1)
    gs[GS_SPEED_K] = k
    frac = (t - k * dg) / dg
    return gs[GS_SPEED_W0] + frac * (gs[GS_SPEED_W1] - gs[GS_SPEED_W0])


@njit(cache=True)
def _pick_sample(gp, teeth, height, strength, k, a, cx, cz, vx, vz, vc, gain, node, pre, acc, w):
    """Add ``w`` × the instantaneous cutting wrench of pick ``k`` at drum angle ``a`` to ``acc[0:6]`` and ``w`` × its
    contact-damping matrix (``acc[6:9]`` = D_xx, D_xz, D_zz, N·s/m) and offset (``acc[9:11]``, N) in the x–z plane
    to the rest of ``acc`` (11,); True if it cuts.

    The uncut chip is measured against the surface the previous passes left (piecewise linear between columns; the
    column this pick cut last in the current pass enters with its pre-cut height ``pre`` when ``node`` is that
    column, -1 for none), normal to the cutting path: ``h = (H(x) - z_tip) cos a``."""
    r = teeth[T_RADIUS, k]
    j = int(teeth[T_STRIP, k])
    sa = math.sin(a)
    ca = math.cos(a)
    x = cx - r * sa
    z = cz - r * ca
    f = (x - gp[GP_X0]) / gp[GP_DX]
    i = int(math.floor(f))
    nx = height.shape[1]
    if i < 0 or i + 1 >= nx:
        return False
    t = f - i
    h_ahead = height[j, i]
    h_behind = pre if node == i + 1 else height[j, i + 1]
    hv = h_ahead + t * (h_behind - h_ahead) - z
    if hv <= 0.0:
        return False
    hu = hv * ca
    if hu <= 0.0:
        return False
    s = strength[j, i] + t * (strength[j, i + 1] - strength[j, i])
    he = gp[GP_H_EDGE]
    wk = gp[GP_WIDTH] / gp[GP_N_STRIPS]
    size = (hu if hu > he else he) * 1.0e3  # Kienzle size effect, h0 = 1 mm, constant below the edge radius
    ft = s * gain * wk * (gp[GP_KC] * hu * size ** (-gp[GP_MC]) + gp[GP_KTE] * (hu / he if hu < he else 1.0))
    # thrust; the process damping (flank ploughing of the wavy surface, linear in the path slope v_n / v_c) and the
    # flank interference beyond the clearance angle are collected as a damping matrix D and offset b (x–z), which
    # grinding_step applies implicitly: F = -D v + b along the pick's inward normal
    fr = gp[GP_KR] * ft
    nx_ = -sa  # outward normal of the pick path (into the material)
    nz_ = -ca
    vn = vx * nx_ + vz * nz_
    # one-sided: the flank only pushes while the pick moves into the material (a contact cannot pull the drum in)
    c = s * wk * gp[GP_PD] / vc if vn > 0.0 else 0.0
    if vn > gp[GP_CLEARANCE] * vc:
        cf = s * wk * gp[GP_FLANK] / vc
        c += cf
        acc[9] += w * cf * gp[GP_CLEARANCE] * vc * nx_
        acc[10] += w * cf * gp[GP_CLEARANCE] * vc * nz_
    acc[6] += w * c * nx_ * nx_
    acc[7] += w * c * nx_ * nz_
    acc[8] += w * c * nz_ * nz_
    fx = ft * ca + fr * sa
    fz = -ft * sa + fr * ca
    fy = gp[GP_KA] * ft * teeth[T_LEAN, k]
    rx = -r * sa
    rz = -r * ca
    ry = teeth[T_Y, k]
    acc[0] += w * fx
    acc[1] += w * fy
    acc[2] += w * fz
    acc[3] += w * (ry * fz - rz * fy)
    acc[4] += w * (rz * fx - rx * fz)
    acc[5] += w * (rx * fy - ry * fx)
    return True


@njit(cache=True)
def _arc_may_cut(height, j, x0, dx, xa, xb, z_low, node, pre):
    """False when no surface node a pick of strip ``j`` can sample on the arc from x = ``xa`` down to ``xb`` [m]
    (the columns around it, and the pre-cut height ``pre`` of column ``node``) reaches above the arc's lowest tip
    height ``z_low`` [m] less 0.1 µm (far above rounding): then every sample of :func:`_pick_sample` is empty."""
    nx = height.shape[1]
    i0 = max(int(math.floor((xb - x0) / dx)) - 1, 0)
    i1 = min(int(math.floor((xa - x0) / dx)) + 2, nx - 1)
    top = -math.inf
    for i in range(i0, i1 + 1):
        if height[j, i] > top:
            top = height[j, i]
    if i0 <= node <= i1 and pre > top:
        top = pre
    return top > z_low - 1.0e-7


@njit(cache=True)
def grinding_step(gp, gs, teeth, height, strength, cx, cz, h):
    """Advance the drum by ``h`` [s] at centre (cx, cz) [m]: cut the height map, set the step-averaged wrench.

    ``height`` / ``strength`` are (n_strips, n_x). The wrench (force [N], moment about the drum centre [Nm], base
    frame) goes to ``gs[GS_WRENCH:GS_WRENCH + 6]``. Nothing is counted in steps: each pick's force is a function of
    its angle, its tip path and the surface, integrated exactly over the arc it sweeps in the step (trapezoid with a
    node at every column it crosses), so halving ``h`` only refines the time quadrature.

    ``gp[GP_DRUM_PATH]`` sets where the drum centre is while the picks sweep: 0 holds it at (cx, cz) for the whole
    step (the tip path jumps by v·h between steps), 1 moves it along its last-step velocity (a first-order hold:
    the tip path is continuous, so the chip of a vibrating drum is resolved at larger ``h``)."""
    if gs[GS_POSE_SET] == 0.0:
        gs[GS_POSE_SET] = 1.0
        gs[GS_POSE_X] = cx
        gs[GS_POSE_Z] = cz
    vx = (cx - gs[GS_POSE_X]) / h
    vz = (cz - gs[GS_POSE_Z]) / h
    gs[GS_POSE_X] = cx
    gs[GS_POSE_Z] = cz
    gs[GS_VX] = vx
    gs[GS_VZ] = vz
    # hydraulic drum motor: load-dependent slip (droop with the last drum torque) + flow fluctuation (OU)
    w = _speed_fluctuation(gp, gs, gs[GS_T])
    load = abs(gs[GS_WRENCH + 4]) / gp[GP_TORQUE_REF]
    if load > 2.0:
        load = 2.0
    ratio = 1.0 + w - gp[GP_SLIP] * load
    if ratio < 0.2:
        ratio = 0.2
    gs[GS_SPEED_RATIO] = ratio
    omega = gp[GP_OMEGA] * ratio
    da = omega * h
    phi0 = gs[GS_ANGLE]
    gs[GS_ANGLE] = phi0 + da
    gs[GS_T] += h
    x0 = gp[GP_X0]
    dx = gp[GP_DX]
    nx = height.shape[1]
    x_end = x0 + (nx - 1) * dx
    wk = gp[GP_WIDTH] / gp[GP_N_STRIPS]
    lin = gp[GP_DRUM_PATH]
    cxm = cx + vx * 0.5 * h if lin else cx  # the centre at mid-step sets which columns the tips cross
    z_low = cz - abs(vz) * h if lin else cz  # the lowest the centre gets in the step
    total = np.zeros(_N_ACC)
    f_prev = np.zeros(_N_ACC)
    f_new = np.zeros(_N_ACC)
    engaged = 0
    for k in range(teeth.shape[1]):
        u0 = phi0 + teeth[T_OFFSET, k] + HALF_PI
        m0 = math.floor(u0 / TWO_PI)
        m1 = math.floor((u0 + da) / TWO_PI)
        a1 = u0 + da - TWO_PI * m1 - HALF_PI
        if m1 != m0:  # the pick entered the lower half in this step: a new pass
            a0 = -HALF_PI
            teeth[T_LAST_I, k] = -1.0
        else:
            a0 = u0 - TWO_PI * m0 - HALF_PI
            if a0 >= HALF_PI:
                continue  # upper half: not cutting
        if a1 > HALF_PI:
            a1 = HALF_PI
        a_start = u0 - TWO_PI * m1 - HALF_PI  # the pick's angle at the step start (below a0 for a new pass)
        if teeth[T_PASS, k] != m1:
            teeth[T_PASS, k] = m1
            teeth[T_GAIN, k] = _pass_gain(gp, k, m1)
        r = teeth[T_RADIUS, k]
        xa = cxm - r * math.sin(a0)  # the tip moves -x on the lower half: from xa down to xb
        xb = cxm - r * math.sin(a1)
        if xa < x0 or xb > x_end:
            continue  # the swept arc is off the block
        j = int(teeth[T_STRIP, k])
        gain = teeth[T_GAIN, k]
        vc = r * omega
        node = int(teeth[T_LAST_I, k])
        pre = teeth[T_LAST_PRE, k]
        # exact shortcut: a tip whose lowest point on the swept arc stays above every surface node it can sample
        # (the columns around [xb, xa] and the pre-cut node) neither cuts nor loads; only the pass bookkeeping runs
        live = _arc_may_cut(height, j, x0, dx, xa, xb, z_low - r * (1.0 if a0 <= 0.0 <= a1 else
                                                                 max(math.cos(a0), math.cos(a1))), node, pre)
        for c in range(_N_ACC):
            f_prev[c] = 0.0
        hit = False
        if live:
            ta = (a0 - a_start) / omega * lin  # time into the step, s
            hit = _pick_sample(gp, teeth, height, strength, k, a0, cx + vx * ta, cz + vz * ta, vx, vz, vc, gain, node,
                               pre, f_prev, 1.0)
        a_prev = a0
        i_hi = min(int(math.floor((xa - x0) / dx)), nx - 1)
        i_lo = max(int(math.floor((xb - x0) / dx)) + 1, 0)
        for i in range(i_hi, i_lo - 1, -1):  # columns crossed in the step, in the order the tip crosses them
            si = (cxm - (x0 + i * dx)) / r
            if si <= -1.0 or si >= 1.0:
                continue
            ai = math.asin(si)
            if ai <= a0 or ai > a1:
                continue
            hi = height[j, i]
            ti = (ai - a_start) / omega * lin
            if live:
                for c in range(_N_ACC):
                    f_new[c] = 0.0
                # the sample at the column, on the surface before this pick cuts it
                hit |= _pick_sample(gp, teeth, height, strength, k, ai, cx + vx * ti, cz + vz * ti, vx, vz, vc, gain,
                                    -1, 0.0, f_new, 1.0)
                for c in range(_N_ACC):
                    total[c] += 0.5 * (f_prev[c] + f_new[c]) * (ai - a_prev)
                    f_prev[c] = f_new[c]
                zi = cz + vz * ti - r * math.cos(ai)
                if hi > zi:  # cut the column down to the tip path
                    gs[GS_REMOVED] += (hi - zi) * dx * wk
                    height[j, i] = zi
            node = i
            pre = hi
            a_prev = ai
        teeth[T_LAST_I, k] = node
        teeth[T_LAST_PRE, k] = pre
        if live:
            for c in range(_N_ACC):
                f_new[c] = 0.0
            t1 = (a1 - a_start) / omega * lin
            hit |= _pick_sample(gp, teeth, height, strength, k, a1, cx + vx * t1, cz + vz * t1, vx, vz, vc, gain, node,
                                pre, f_new, 1.0)
            for c in range(_N_ACC):
                total[c] += 0.5 * (f_prev[c] + f_new[c]) * (a1 - a_prev)
        if hit:
            engaged += 1
    for c in range(_N_ACC):
        total[c] /= da  # time average over the step: (1/h) ∫ F dt = (1/Δφ) ∫ F dφ
    # the drum body (radius R - protrusion) against uncut material: elastic + damped, radial (a safety stop: the
    # picks normally remove the material before the body reaches it)
    rb = gp[GP_RADIUS] - gp[GP_PROTRUSION]
    seg = rb * (2.5 / (_N_BODY - 1))  # arc length per body sample, m
    kb = gp[GP_STIFFNESS] * wk * seg
    cb = gp[GP_BODY_DAMPING] * wk * seg
    for j in range(height.shape[0]):
        for q in range(_N_BODY):
            sa = _BODY_SIN[q]
            ca = _BODY_COS[q]
            x = cx - rb * sa
            i = int((x - x0) / dx)
            if 0 <= i < nx:
                pen = height[j, i] - (cz - rb * ca)
                if pen > 0.0:
                    f = strength[j, i] * kb * pen  # elastic, explicit (kb is far below the explicit limit)
                    total[0] += f * sa
                    total[2] += f * ca
                    cbs = strength[j, i] * cb  # damping, one-sided (only while penetrating), implicit
                    total[6] += cbs * sa * sa
                    total[7] += cbs * sa * ca
                    total[8] += cbs * ca * ca
    # contact damping, linearised implicit Euler with the drum's apparent inverse mass A (x–z, 2×2, from the
    # simulator each tick): v⁺ = v + h A (b − D v⁺)  →  F = b − D v⁺ = b − D (I + h A D)⁻¹ (v + h A b).
    # Stable for any damping (a rigid limit: F → −v / (h A)), equal to the explicit force for small h A D.
    d00, d01, d11 = total[6], total[7], total[8]
    b0, b1 = total[9], total[10]
    a00, a01, a11 = gs[GS_APP_XX], gs[GS_APP_XZ], gs[GS_APP_ZZ]
    m00 = 1.0 + h * (a00 * d00 + a01 * d01)
    m01 = h * (a00 * d01 + a01 * d11)
    m10 = h * (a01 * d00 + a11 * d01)
    m11 = 1.0 + h * (a01 * d01 + a11 * d11)
    r0 = vx + h * (a00 * b0 + a01 * b1)
    r1 = vz + h * (a01 * b0 + a11 * b1)
    det = m00 * m11 - m01 * m10
    vx_new = (m11 * r0 - m01 * r1) / det
    vz_new = (m00 * r1 - m10 * r0) / det
    total[0] += b0 - (d00 * vx_new + d01 * vz_new)
    total[2] += b1 - (d01 * vx_new + d11 * vz_new)
    for c in range(6):
        gs[GS_WRENCH + c] = total[c]
    gs[GS_ENGAGED] = engaged


@njit(cache=True)
def surface_clearance(gp, height, cx, cz):
    """Smallest vertical gap [m] between the drum circle (largest pick radius) and the material (inf off block)."""
    r = gp[GP_R_MAX]
    x0 = gp[GP_X0]
    dx = gp[GP_DX]
    nx = height.shape[1]
    i0 = max(int(math.ceil((cx - r - x0) / dx)), 0)
    i1 = min(int(math.floor((cx + r - x0) / dx)), nx - 1)
    if i1 < i0:
        return math.inf
    best = math.inf
    for i in range(i0, i1 + 1):
        x = x0 + dx * i - cx
        zc = cz - math.sqrt(max(r * r - x * x, 0.0))
        for j in range(height.shape[0]):
            g = zc - height[j, i]
            if g < best:
                best = g
    return best


# ---------------------------------------------------------------------------------------------- simulator tick
@njit(cache=True)
def substep_pre(k, u, ss, ids, hp, hs, gp, gs, teeth, height, strength, qpos, qvel, qfrc, xfrc, site_xpos, xipos,
                jac):
    """Physics step ``k`` of a tick before ``mj_step``: hydraulic torques → ``qfrc``, cutting wrench → ``xfrc``.

    ``site_xpos`` / ``xipos`` come from the forward pass inside the last ``mj_step``, which ran before it integrated:
    they are the pose of the previous step, one step behind ``qpos``. With ``ss[SS_DRUM_CURRENT]`` the drum centre
    is advanced to this step's pose with the drum site's translational Jacobian ``jac`` (3, nv; from the tick
    start): x(q_k) = x(q_{k-1}) + h·J·q̇_k, exact to first order for MuJoCo's q_k = q_{k-1} + h·q̇_k."""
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
    rx = c0 - xipos[gid, 0]  # the drum centre's offset from the grinder's centre of mass (one pose: rigid)
    ry = c1 - xipos[gid, 1]
    rz = c2 - xipos[gid, 2]
    if ss[SS_DRUM_CURRENT] != 0.0:
        e0 = 0.0
        e2 = 0.0
        for i in range(qvel.shape[0]):
            e0 += jac[0, i] * qvel[i]
            e2 += jac[2, i] * qvel[i]
        c0 += h * e0
        c2 += h * e2
    grinding_step(gp, gs, teeth, height, strength, c0, c2, h)
    fx = gs[GS_WRENCH]
    fy = gs[GS_WRENCH + 1]
    fz = gs[GS_WRENCH + 2]
    mx = gs[GS_WRENCH + 3]
    my = gs[GS_WRENCH + 4]
    mz = gs[GS_WRENCH + 5]
    xfrc[gid, 0] = fx
    xfrc[gid, 1] = fy
    xfrc[gid, 2] = fz
    xfrc[gid, 3] = mx + ry * fz - rz * fy
    xfrc[gid, 4] = my + rz * fx - rx * fz
    xfrc[gid, 5] = mz + rx * fy - ry * fx


@njit(cache=True)
def _sos_step(sos, z, c, x):
    """One sample ``x`` through the second-order sections ``sos`` (n, 6) with state ``z[c]`` (n, 2) (DF-II T)."""
    y = x
    for s in range(sos.shape[0]):
        b0 = sos[s, 0]
        b1 = sos[s, 1]
        b2 = sos[s, 2]
        a1 = sos[s, 4]
        a2 = sos[s, 5]
        out = b0 * y + z[c, s, 0]
        z[c, s, 0] = b1 * y - a1 * out + z[c, s, 1]
        z[c, s, 1] = b2 * y - a2 * out
        y = out
    return y


@njit(cache=True)
def substep_post(k, n_sub, ss, hs, gs, sensordata, act_force, sos, zf, xdp, out):
    """Physics step ``k`` after ``mj_step``: advance time; the 1 kHz signals through the pressure transducers
    (first-order lag, coefficient ``ss[SS_DP_ALPHA]``, state ``xdp`` (3,); the signal is ``p_A − c p_B`` with
    ``c = ss[SS_PB_COEF + j]``: Δp or the load pressure) and the logger's anti-alias IIR (``sos``, state ``zf``
    (n_ch, n_sec, 2)); the filtered values go to ``out[OUT_Y:OUT_Y + 18]`` (sampled at the end of the tick)."""
    ss[SS_T_PHYS] += ss[SS_H]
    for j in range(6):
        out[OUT_Y + j] = _sos_step(sos, zf, j, sensordata[j])
    alpha = ss[SS_DP_ALPHA]
    for j in range(3):
        xdp[j] += alpha * (hs[j, HS_PA] - ss[SS_PB_COEF + j] * hs[j, HS_PB] - xdp[j])
        out[OUT_Y + 6 + j] = _sos_step(sos, zf, 6 + j, xdp[j])
        out[OUT_Y + 9 + j] = _sos_step(sos, zf, 9 + j, act_force[j])
    for j in range(6):
        out[OUT_Y + 12 + j] = _sos_step(sos, zf, 12 + j, gs[GS_WRENCH + j])


@njit(cache=True)
def finish_tick(ss, ids, hp, hs, gp, height, qpos, qvel, site_xpos, frictionloss, jac, out):
    """End of a tick: seal friction → ``frictionloss``, the SimStep truths and the divergence flag → ``out``.

    The drum centre (``OUT_DRUM``, and the contact and depth flags taken from it) is the pose the cut takes: with
    ``ss[SS_DRUM_CURRENT]`` that of the final ``qpos`` (``site_xpos`` advanced by h·J·q̇, as in
    :func:`substep_pre`), else ``site_xpos`` as read (one physics step behind ``qpos``)."""
    nc = 18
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
    cy = site_xpos[dsid, 1]
    cz = site_xpos[dsid, 2]
    if ss[SS_DRUM_CURRENT] != 0.0:
        e0 = 0.0
        e1 = 0.0
        e2 = 0.0
        for i in range(qvel.shape[0]):
            e0 += jac[0, i] * qvel[i]
            e1 += jac[1, i] * qvel[i]
            e2 += jac[2, i] * qvel[i]
        h = ss[SS_H]
        cx += h * e0
        cy += h * e1
        cz += h * e2
    out[OUT_DRUM] = cx
    out[OUT_DRUM + 1] = cy
    out[OUT_DRUM + 2] = cz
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
        elif j < 6:  # arm joints (the tool mount's joints are bounded by their springs)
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
def tick(fn, m_addr, d_addr, n_sub, u, ss, ids, hp, hs, gp, gs, teeth, height, strength, sos, zf, xdp,
         qpos, qvel, qfrc, xfrc, site_xpos, xipos, sensordata, act_force, frictionloss, jac, out):
    """One control tick: ``n_sub`` × (:func:`substep_pre`, ``mj_step`` at address ``fn``, :func:`substep_post`),
    then :func:`finish_tick`."""
    for k in range(n_sub):
        substep_pre(k, u, ss, ids, hp, hs, gp, gs, teeth, height, strength, qpos, qvel, qfrc, xfrc, site_xpos,
                    xipos, jac)
        _call_mj_step(fn, m_addr, d_addr)
        substep_post(k, n_sub, ss, hs, gs, sensordata, act_force, sos, zf, xdp, out)
    finish_tick(ss, ids, hp, hs, gp, height, qpos, qvel, site_xpos, frictionloss, jac, out)


# ---------------------------------------------------------------------------------------------- valve mapping
# valve-mapping parameters/state ``vm``
(VM_L2, VM_L3, VM_TL, VM_LAM2, VM_MAX_REF_ERR, VM_POS_GAIN, VM_VEL_GAIN, VM_DT) = range(8)
VM_QREF = 8
VM_GAIN = 11
VM_DB = 14
VM_BLEND = 17
VM_N = 18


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
        # dead-band inverse, blended in over a small command band (the rate a joint error of ``VM_BLEND`` rad asks
        # for): a continuous inverse, so a joint at rest on its reference does not bang between ±dead band
        db = vm[VM_DB + i]
        band = pg * vm[VM_BLEND] / abs(gain)
        w = min(abs(u) / band, 1.0) if band > 0.0 else 1.0
        u = (1.0 if u > 0.0 else -1.0) * db * w + u * (1.0 - db)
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
                    ft_fs, drift_std, noise_frac, z, q_out, dp_out, ft_out):
    """:class:`SensorSuite` encoders + pressures + force_torque of one tick from the standard normals ``z``
    (n + 12,): Δp noise, F/T drift increments, F/T noise (in that order).

    ``dp_true`` is the anti-aliased Δp seen by the joint-mounted transducers; the reading adds the transducer's
    offset and white noise and the logger's quantisation."""
    for i in range(q_out.shape[0]):
        q_out[i] = np.round((qpos[i] + enc_offset[i]) / enc_res) * enc_res
    n = dp_out.shape[0]
    for i in range(n):
        noisy = dp_true[i] + dp_offset[i] + (0.0 + dp_std * z[i])
        dp_out[i] = np.round(noisy / dp_lsb) * dp_lsb
    for i in range(6):
        ft_drift[i] += (0.0 + drift_std * z[n + i]) * ft_fs[i]
    for i in range(6):
        ft_out[i] = ft_true[i] + ft_bias[i] + ft_drift[i] + (0.0 + noise_frac * z[n + 6 + i]) * ft_fs[i]
