"""Valve-controlled hydraulic joint actuators (lumped-fluid model, Merritt/Watton form), pure-Python floats.

One :class:`HydraulicActuator` drives one revolute joint, either through a linear cylinder on a triangle linkage
(J2, J3) or a rotary vane actuator (J4). Per physics step ``h``:

* spool: first-order lag ``dx_v/dt = (u - x_v) / tau_v`` with an overlap dead band ``x_db`` (fraction of stroke);
* orifice flow of a 4/3 closed-centre valve, turbulent ``Q = K_v x_e sign(Δp) sqrt|Δp|`` with a laminar patch for
  ``|Δp| < dp_lin`` (``K_v = Q_nom / sqrt(dp_nom)``); ``x_e > 0`` connects P→A and B→T;
* chamber continuity ``dp_A/dt = β/V_A (Q_A - A_A ẏ - C_il (p_A - p_B))``,
  ``dp_B/dt = β/V_B (Q_B + A_B ẏ + C_il (p_A - p_B))`` with volumes from the piston position, integrated with a
  linearised implicit Euler step on the orifice/leakage conductance (stable for any valve opening at 1 ms);
* force ``F = A_A p_A - A_B p_B`` and joint torque ``τ = (dl/dq) F`` with the analytic moment arm of the linkage
  ``l(q) = sqrt(a² + b² - 2ab cos(q0 + s q))`` (``ẏ = (dl/dq) q̇``), or ``τ = s D_r (p_A - p_B)`` for a rotary actuator.

Seal friction (Stribeck/Coulomb + viscous) is not integrated here but handed to MuJoCo as joint ``frictionloss`` and
``damping`` (constraint-based and implicit, hence stable at stick); :meth:`HydraulicActuator.seal_friction_torque`
gives the pressure-dependent Coulomb level for that. Pressures are in Pa, flows in m³/s, lengths in m.

:class:`HydraulicActuator` is the reference (pure-Python floats); the simulator runs the same update compiled
(:func:`fdn_env.kernels.hydraulic_step`) on the arrays of :func:`pack_actuators` and mirrors the state back into
the actuator objects after every tick (:func:`unpack_actuators`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace

import numpy as np

__all__ = [
    "ActuatorParams", "HydraulicActuator", "SupplyParams", "supply_pressure", "default_actuator_params",
    "pack_actuators", "unpack_actuators",
]

P_TANK = 0.3e6  # return line pressure, Pa
P_MIN = 0.05e6  # cavitation clamp, Pa


@dataclass(frozen=True)
class ActuatorParams:
    """Parameters of one valve + actuator (SI units).

    Attributes:
        kind: "cylinder" (linkage, moment arm r(q)) or "rotary" (displacement ``D_r``).
        sign: +1/-1, direction of the torque produced by a positive force / pressure difference.
        area_a, area_b: cylinder piston and annulus areas, m² (rotary: both = ``displacement``).
        link_a, link_b, link_q0: linkage anchor distances [m] and angle offset [rad] (cylinder only).
        stroke: cylinder stroke [m] (rotary: chamber swept angle [rad]).
        q_nominal: joint angle at which the piston sits mid stroke, rad.
        displacement: rotary displacement, m³/rad.
        hose_volume: dead volume per chamber, m³.
        beta: effective bulk modulus (oil + hoses + air), Pa.
        leakage: cross-piston leakage coefficient, m³/(s·Pa).
        q_nom, dp_nom: valve nominal flow [m³/s] at nominal pressure drop [Pa] per metering edge, full opening.
        dp_lin: laminar transition pressure drop, Pa.
        tau_spool: spool time constant, s.
        deadband: spool overlap as a fraction of full opening.
        coulomb_force, coulomb_pressure_coeff: seal friction ``F_c = F_0 + c_p (p_A A_A + p_B A_B)`` [N, N/N];
            rotary: torque units.
        viscous: viscous friction in joint coordinates, Nm·s/rad.
        breakaway_ratio, stribeck_velocity: Stribeck curve, static/Coulomb ratio and its velocity scale (rod
            speed in m/s; rotary: rad/s).
        relief: relief pressure, Pa.
    """

    kind: str = "cylinder"
    sign: float = -1.0
    area_a: float = math.pi * 0.063**2 / 4.0
    area_b: float = math.pi * (0.063**2 - 0.035**2) / 4.0
    link_a: float = 0.35
    link_b: float = 0.12
    link_q0: float = 0.51
    stroke: float = 0.20
    q_nominal: float = -0.94
    displacement: float = 3.0e-5
    hose_volume: float = 1.2e-4
    beta: float = 0.9e9
    leakage: float = 2.0e-14
    q_nom: float = 6.0e-6
    dp_nom: float = 3.5e6
    dp_lin: float = 0.2e6
    tau_spool: float = 0.012
    deadband: float = 0.03
    coulomb_force: float = 120.0
    coulomb_pressure_coeff: float = 0.004
    viscous: float = 400.0
    breakaway_ratio: float = 1.2
    stribeck_velocity: float = 0.005
    relief: float = 23.0e6

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return asdict(self)


def default_actuator_params() -> tuple[ActuatorParams, ActuatorParams, ActuatorParams]:
    """Nominal parameters of the J2 (shoulder cylinder), J3 (elbow cylinder) and J4 (rotary wrist) actuators."""
    j2 = ActuatorParams(link_q0=0.51, q_nominal=-0.94, viscous=4000.0)
    j3 = ActuatorParams(
        area_a=math.pi * 0.05**2 / 4.0,
        area_b=math.pi * (0.05**2 - 0.028**2) / 4.0,
        link_a=0.30,
        link_b=0.11,
        link_q0=3.02,
        q_nominal=1.57,
        q_nom=4.0e-6,
        coulomb_force=90.0,
        viscous=2000.0,
    )
    j4 = ActuatorParams(
        kind="rotary",
        sign=-1.0,
        area_a=8.0e-5,
        area_b=8.0e-5,
        displacement=8.0e-5,
        stroke=1.5,
        q_nominal=-0.63,
        hose_volume=4.0e-5,
        q_nom=3.2e-6,
        coulomb_force=8.0,
        coulomb_pressure_coeff=0.004,
        viscous=800.0,
    )
    return j2, j3, j4


@dataclass(frozen=True)
class SupplyParams:
    """Supply pressure: constant ``pressure`` [Pa] with optional ripple (relative amplitude at ``ripple_hz``)."""

    pressure: float = 18.0e6
    ripple: float = 0.0
    ripple_hz: float = 225.0

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return asdict(self)


def supply_pressure(params: SupplyParams, t: float) -> float:
    """Supply pressure at time ``t`` [s], Pa."""
    if params.ripple == 0.0:
        return params.pressure
    return params.pressure * (1.0 + params.ripple * math.sin(2.0 * math.pi * params.ripple_hz * t))


def _root(dp: float, dp_lin: float, sqrt_lin: float) -> float:
    """sign(dp) sqrt|dp| with a linear patch below ``dp_lin``."""
    if dp >= dp_lin:
        return math.sqrt(dp)
    if dp <= -dp_lin:
        return -math.sqrt(-dp)
    return dp / sqrt_lin


def _droot(dp: float, dp_lin: float, sqrt_lin: float) -> float:
    """Derivative of :func:`_root` with respect to ``dp``."""
    a = abs(dp)
    if a >= dp_lin:
        return 0.5 / math.sqrt(a)
    return 1.0 / sqrt_lin


class HydraulicActuator:
    """State and one-step update of one valve-controlled joint actuator (pure-Python floats, no allocation)."""

    __slots__ = (
        "p", "kind", "sign", "area_a", "area_b", "kv", "dp_lin", "sqrt_lin", "beta", "leak", "tau_spool",
        "deadband", "relief", "hose", "ab2", "two_ab", "a2b2", "q0", "l_ref", "stroke", "q_nominal",
        "pressure_a", "pressure_b", "spool", "torque", "rod_velocity",
    )

    def __init__(self, params: ActuatorParams):
        if params.kind not in ("cylinder", "rotary"):
            raise ValueError(f"ActuatorParams.kind must be 'cylinder' or 'rotary', got {params.kind!r}")
        for name in ("area_a", "area_b", "hose_volume", "beta", "q_nom", "dp_nom", "dp_lin", "tau_spool"):
            if not getattr(params, name) > 0:
                raise ValueError(f"ActuatorParams.{name} must be > 0, got {getattr(params, name)!r}")
        self.p = params
        self.kind = params.kind
        self.sign = float(params.sign)
        if params.kind == "rotary":
            self.area_a = self.area_b = float(params.displacement)
        else:
            self.area_a, self.area_b = float(params.area_a), float(params.area_b)
        self.kv = params.q_nom / math.sqrt(params.dp_nom)
        self.dp_lin = float(params.dp_lin)
        self.sqrt_lin = math.sqrt(params.dp_lin)
        self.beta = float(params.beta)
        self.leak = float(params.leakage)
        self.tau_spool = float(params.tau_spool)
        self.deadband = float(params.deadband)
        self.relief = float(params.relief)
        self.hose = float(params.hose_volume)
        self.ab2 = params.link_a * params.link_b
        self.two_ab = 2.0 * self.ab2
        self.a2b2 = params.link_a**2 + params.link_b**2
        self.q0 = float(params.link_q0)
        self.stroke = float(params.stroke)
        self.q_nominal = float(params.q_nominal)
        self.l_ref = self.length(self.q_nominal) - 0.5 * self.stroke if self.kind == "cylinder" else 0.0
        self.pressure_a = self.pressure_b = 2.0e6
        self.spool = 0.0
        self.torque = 0.0
        self.rod_velocity = 0.0

    # ---------------------------------------------------------------- geometry
    def length(self, q: float) -> float:
        """Cylinder length l(q) [m] (cylinder) or swept angle s(q - q_nominal) [rad] (rotary)."""
        if self.kind == "rotary":
            return self.sign * (q - self.q_nominal)
        return math.sqrt(self.a2b2 - self.two_ab * math.cos(self.q0 + self.sign * q))

    def moment_arm(self, q: float) -> float:
        """dl/dq: torque per unit actuator force [m] (rotary: ``sign * D_r`` per unit Δp, m³/rad)."""
        if self.kind == "rotary":
            return self.sign * self.area_a
        ang = self.q0 + self.sign * q
        return self.sign * self.ab2 * math.sin(ang) / math.sqrt(self.a2b2 - self.two_ab * math.cos(ang))

    def _volumes(self, q: float) -> tuple[float, float]:
        if self.kind == "rotary":
            y = self.sign * (q - self.q_nominal) + 0.5 * self.stroke
        else:
            y = self.length(q) - self.l_ref
        y = min(max(y, 0.0), self.stroke)
        return self.hose + self.area_a * y, self.hose + self.area_b * (self.stroke - y)

    # ---------------------------------------------------------------- state
    def set_equilibrium(self, q: float, torque: float, pressure_b: float) -> None:
        """Set chamber pressures so the actuator produces ``torque`` [Nm] at ``q`` with ``p_B = pressure_b``."""
        if self.kind == "rotary":
            dp = torque / (self.sign * self.area_a)
            self.pressure_b = pressure_b
            self.pressure_a = pressure_b + dp
            if self.pressure_a < P_MIN + 0.2e6:
                self.pressure_a = pressure_b
                self.pressure_b = pressure_b - dp
        else:
            force = torque / self.moment_arm(q)
            self.pressure_b = pressure_b
            self.pressure_a = (force + self.area_b * pressure_b) / self.area_a
            if self.pressure_a < P_MIN + 0.2e6:
                self.pressure_a = pressure_b
                self.pressure_b = (self.area_a * pressure_b - force) / self.area_b
        self.spool = 0.0
        self.torque = torque

    @property
    def delta_p(self) -> float:
        """Differential pressure p_A - p_B [Pa] (the sensor channel)."""
        return self.pressure_a - self.pressure_b

    def force(self) -> float:
        """Actuator force ``A_A p_A - A_B p_B`` [N] (rotary: Δp·D_r in Nm per unit moment arm)."""
        return self.area_a * self.pressure_a - self.area_b * self.pressure_b

    def seal_friction_torque(self, q: float, qdot: float = 0.0) -> float:
        """Seal friction level in joint coordinates [Nm]: pressure-dependent Coulomb friction on a Stribeck curve.

        ``F = (F_0 + c_p (p_A A_A + p_B A_B)) (1 + (k_s - 1) exp(-(v / v_s)^2))`` at rod speed ``v``.
        """
        pr = self.p
        load = self.area_a * self.pressure_a + self.area_b * self.pressure_b
        r = self.moment_arm(q)
        v = r * qdot if self.kind == "cylinder" else qdot
        stribeck = 1.0 + (pr.breakaway_ratio - 1.0) * math.exp(-((v / pr.stribeck_velocity) ** 2))
        level = (pr.coulomb_force + pr.coulomb_pressure_coeff * load) * stribeck
        if self.kind == "rotary":
            return level
        return abs(r) * level

    def hydraulic_stiffness(self, q: float) -> float:
        """Oil-column joint stiffness ``(dl/dq)² β (A_A²/V_A + A_B²/V_B)`` [Nm/rad]."""
        va, vb = self._volumes(q)
        r = self.moment_arm(q)
        if self.kind == "rotary":
            return self.beta * self.area_a**2 * (1.0 / va + 1.0 / vb)
        return r * r * self.beta * (self.area_a**2 / va + self.area_b**2 / vb)

    # ---------------------------------------------------------------- dynamics
    def step(self, command: float, q: float, qdot: float, p_supply: float, h: float) -> float:
        """Advance by ``h`` [s] with valve ``command`` in [-1, 1] at joint state (q [rad], q̇ [rad/s]).

        Returns:
            the joint torque τ [Nm].
        """
        self.spool += (command - self.spool) * (h / (self.tau_spool + h))
        xv = self.spool
        db = self.deadband
        if xv > db:
            xe = (xv - db) / (1.0 - db)
        elif xv < -db:
            xe = (xv + db) / (1.0 - db)
        else:
            xe = 0.0
        pa = self.pressure_a
        pb = self.pressure_b
        kv = self.kv
        lin = self.dp_lin
        sl = self.sqrt_lin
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
        r = self.moment_arm(q)
        v = r * qdot if self.kind == "cylinder" else self.sign * qdot
        self.rod_velocity = v
        va, vb = self._volumes(q)
        leak = self.leak * (pa - pb)
        ca = self.beta / va
        cb = self.beta / vb
        pa += h * ca * (qa - self.area_a * v - leak) / (1.0 + h * ca * (ga + self.leak))
        pb += h * cb * (qb + self.area_b * v + leak) / (1.0 + h * cb * (gb + self.leak))
        relief = self.relief
        pa = P_MIN if pa < P_MIN else (relief if pa > relief else pa)
        pb = P_MIN if pb < P_MIN else (relief if pb > relief else pb)
        self.pressure_a = pa
        self.pressure_b = pb
        if self.kind == "rotary":
            tau = self.sign * self.area_a * (pa - pb)
        else:
            tau = r * (self.area_a * pa - self.area_b * pb)
        self.torque = tau
        return tau

    def with_params(self, **changes) -> HydraulicActuator:
        """A fresh actuator with some parameters replaced (state not copied)."""
        return HydraulicActuator(replace(self.p, **changes))


def pack_actuators(actuators: Sequence[HydraulicActuator]) -> tuple[np.ndarray, np.ndarray]:
    """Packed parameters (n, ``kernels.HP_N``) and state (n, ``kernels.HS_N``) of actuators for ``fdn_env.kernels``."""
    from fdn_env import kernels as k

    hp = np.zeros((len(actuators), k.HP_N))
    hs = np.zeros((len(actuators), k.HS_N))
    for j, a in enumerate(actuators):
        p = a.p
        row = hp[j]
        row[k.HP_ROTARY] = 1.0 if a.kind == "rotary" else 0.0
        row[k.HP_SIGN] = a.sign
        row[k.HP_AREA_A] = a.area_a
        row[k.HP_AREA_B] = a.area_b
        row[k.HP_KV] = a.kv
        row[k.HP_DP_LIN] = a.dp_lin
        row[k.HP_SQRT_LIN] = a.sqrt_lin
        row[k.HP_BETA] = a.beta
        row[k.HP_LEAK] = a.leak
        row[k.HP_TAU] = a.tau_spool
        row[k.HP_DB] = a.deadband
        row[k.HP_RELIEF] = a.relief
        row[k.HP_HOSE] = a.hose
        row[k.HP_AB2] = a.ab2
        row[k.HP_TWO_AB] = a.two_ab
        row[k.HP_A2B2] = a.a2b2
        row[k.HP_Q0] = a.q0
        row[k.HP_L_REF] = a.l_ref
        row[k.HP_STROKE] = a.stroke
        row[k.HP_Q_NOMINAL] = a.q_nominal
        row[k.HP_COULOMB] = p.coulomb_force
        row[k.HP_COULOMB_P] = p.coulomb_pressure_coeff
        row[k.HP_BREAKAWAY] = p.breakaway_ratio
        row[k.HP_STRIBECK_V] = p.stribeck_velocity
        hs[j] = (a.pressure_a, a.pressure_b, a.spool, a.torque, a.rod_velocity)
    return hp, hs


def unpack_actuators(hs: np.ndarray, actuators: Sequence[HydraulicActuator]) -> None:
    """Copy packed state ``hs`` (n, ``kernels.HS_N``) back into the actuator objects."""
    for a, (pa, pb, spool, torque, rod_v) in zip(actuators, hs.tolist(), strict=True):
        a.pressure_a = pa
        a.pressure_b = pb
        a.spool = spool
        a.torque = torque
        a.rod_velocity = rod_v
