"""Valve-controlled hydraulic joint actuators (lumped-fluid model, Merritt/Watton form).

One :class:`HydraulicActuator` drives one revolute joint, either through a linear cylinder on a triangle linkage
(J2, J3) or a rotary vane actuator (J4). Per physics step ``h`` (:func:`fdn_env.kernels.hydraulic_step`, the one
implementation, also used by :meth:`HydraulicActuator.step`):

* spool: first-order lag ``dx_v/dt = (u - x_v) / tau_v`` with an overlap dead band ``x_db`` (fraction of stroke);
* orifice flow of a 4/3 closed-centre valve, turbulent ``Q = K_v x_e sign(Δp) sqrt|Δp|`` with a laminar patch for
  ``|Δp| < dp_lin`` (``K_v = Q_nom / sqrt(dp_nom)``); ``x_e > 0`` connects P→A and B→T;
* chamber continuity ``dp_A/dt = β/V_A (Q_A - A_A ẏ - C_il (p_A - p_B))``,
  ``dp_B/dt = β/V_B (Q_B + A_B ẏ + C_il (p_A - p_B))`` with volumes from the piston position plus the hose/dead
  volume, integrated with a linearised implicit Euler step on the orifice/leakage conductance;
* force ``F = A_A p_A - A_B p_B`` and joint torque ``τ = (dl/dq) F`` with the analytic moment arm of the linkage
  ``l(q) = sqrt(a² + b² - 2ab cos(q0 + s q))`` (``ẏ = (dl/dq) q̇``), or ``τ = s D_r (p_A - p_B)`` for a rotary actuator.

Seal friction (Stribeck/Coulomb + viscous) is handed to MuJoCo as joint ``frictionloss`` and ``damping``
(constraint-based and implicit, hence stable at stick); :meth:`HydraulicActuator.seal_friction_torque` gives the
pressure-dependent Coulomb level. Pressures in Pa, flows in m³/s, lengths in m.

Component sizes (``default_actuator_params``; source classes and ranges in ``docs/physics_parameters.md``): J2 shoulder
cylinder 80/45 mm × 250 mm stroke with a 14.7 L/min (at 35 bar per edge) proportional valve, J3 elbow cylinder
63/36 mm × 220 mm with 10 L/min, J4 rotary vane actuator 3.0e-5 m³/rad with 1.2 L/min; supply 16–21 MPa, relief
23 MPa. The operator's mm/s feeds use a small fraction of the valves' 30–60 °/s reach.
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
    area_a: float = math.pi * 0.080**2 / 4.0
    area_b: float = math.pi * (0.080**2 - 0.045**2) / 4.0
    link_a: float = 0.50
    link_b: float = 0.14
    link_q0: float = 0.635
    stroke: float = 0.25
    q_nominal: float = -0.936
    displacement: float = 3.0e-5
    hose_volume: float = 2.5e-4
    beta: float = 0.9e9
    leakage: float = 2.0e-13
    q_nom: float = 14.7 / 60000.0
    dp_nom: float = 3.5e6
    dp_lin: float = 0.2e6
    tau_spool: float = 0.010
    deadband: float = 0.02
    coulomb_force: float = 300.0
    coulomb_pressure_coeff: float = 0.004
    viscous: float = 1000.0
    breakaway_ratio: float = 1.3
    stribeck_velocity: float = 0.005
    relief: float = 23.0e6

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return asdict(self)


def default_actuator_params() -> tuple[ActuatorParams, ActuatorParams, ActuatorParams]:
    """Nominal parameters of the J2 (shoulder cylinder), J3 (elbow cylinder) and J4 (rotary wrist) actuators.

    Each cylinder's linkage puts the piston mid-stroke with the largest moment arm at the working pose (drum at
    x ≈ 0.9 m, cut depth ≈ 13 mm); pin-to-pin retracted length minus stroke (the dead length of end caps, piston
    and rod guide) is 0.14 m for J2 and 0.13 m for J3.
    """
    j2 = ActuatorParams()
    j3 = ActuatorParams(
        area_a=math.pi * 0.063**2 / 4.0,
        area_b=math.pi * (0.063**2 - 0.036**2) / 4.0,
        link_a=0.45,
        link_b=0.12,
        link_q0=3.137,
        stroke=0.22,
        q_nominal=1.566,
        hose_volume=4.0e-4,
        q_nom=10.0 / 60000.0,
        coulomb_force=220.0,
        viscous=400.0,
    )
    j4 = ActuatorParams(
        kind="rotary",
        sign=-1.0,
        area_a=3.0e-5,
        area_b=3.0e-5,
        displacement=3.0e-5,
        stroke=1.5,
        q_nominal=-0.63,
        hose_volume=4.0e-4,
        leakage=1.0e-13,  # vane seals: ~0.06 L/min at 10 MPa (vane-actuator datasheets: tens of cm³/min)
        q_nom=1.2 / 60000.0,
        coulomb_force=12.0,
        coulomb_pressure_coeff=0.002,
        viscous=50.0,
        stribeck_velocity=0.02,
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


class HydraulicActuator:
    """Parameters, packed state and one-step update of one valve-controlled joint actuator.

    The state lives in ``state`` (``kernels.HS_N``,) and the packed parameters in ``row`` (``kernels.HP_N``,);
    :meth:`step` is :func:`fdn_env.kernels.hydraulic_step` on them (the simulator runs the same kernel on the
    stacked arrays of :func:`pack_actuators`).
    """

    def __init__(self, params: ActuatorParams):
        from fdn_env import kernels as k

        if params.kind not in ("cylinder", "rotary"):
            raise ValueError(f"ActuatorParams.kind must be 'cylinder' or 'rotary', got {params.kind!r}")
        for name in ("area_a", "area_b", "hose_volume", "beta", "q_nom", "dp_nom", "dp_lin", "tau_spool",
                     "stroke", "stribeck_velocity"):
            if not getattr(params, name) > 0:
                raise ValueError(f"ActuatorParams.{name} must be > 0, got {getattr(params, name)!r}")
        if not 0.0 <= params.deadband < 1.0:
            raise ValueError(f"ActuatorParams.deadband must be in [0, 1), got {params.deadband!r}")
        self.p = params
        self.kind = params.kind
        self.sign = float(params.sign)
        if params.kind == "rotary":
            self.area_a = self.area_b = float(params.displacement)
        else:
            self.area_a, self.area_b = float(params.area_a), float(params.area_b)
        self.kv = params.q_nom / math.sqrt(params.dp_nom)
        self.deadband = float(params.deadband)
        self.ab2 = params.link_a * params.link_b
        self.two_ab = 2.0 * self.ab2
        self.a2b2 = params.link_a**2 + params.link_b**2
        self.l_ref = self.length(params.q_nominal) - 0.5 * params.stroke if self.kind == "cylinder" else 0.0
        row = np.zeros(k.HP_N)
        row[k.HP_ROTARY] = 1.0 if self.kind == "rotary" else 0.0
        row[k.HP_SIGN] = self.sign
        row[k.HP_AREA_A] = self.area_a
        row[k.HP_AREA_B] = self.area_b
        row[k.HP_KV] = self.kv
        row[k.HP_DP_LIN] = params.dp_lin
        row[k.HP_SQRT_LIN] = math.sqrt(params.dp_lin)
        row[k.HP_BETA] = params.beta
        row[k.HP_LEAK] = params.leakage
        row[k.HP_TAU] = params.tau_spool
        row[k.HP_DB] = params.deadband
        row[k.HP_RELIEF] = params.relief
        row[k.HP_HOSE] = params.hose_volume
        row[k.HP_AB2] = self.ab2
        row[k.HP_TWO_AB] = self.two_ab
        row[k.HP_A2B2] = self.a2b2
        row[k.HP_Q0] = params.link_q0
        row[k.HP_L_REF] = self.l_ref
        row[k.HP_STROKE] = params.stroke
        row[k.HP_Q_NOMINAL] = params.q_nominal
        row[k.HP_COULOMB] = params.coulomb_force
        row[k.HP_COULOMB_P] = params.coulomb_pressure_coeff
        row[k.HP_BREAKAWAY] = params.breakaway_ratio
        row[k.HP_STRIBECK_V] = params.stribeck_velocity
        self.row = row
        self.state = np.zeros(k.HS_N)
        self.state[k.HS_PA] = self.state[k.HS_PB] = 2.0e6

    # ---------------------------------------------------------------- state views
    def _get(self, col: str) -> float:
        from fdn_env import kernels as k

        return float(self.state[getattr(k, col)])

    @property
    def pressure_a(self) -> float:
        """Chamber A pressure, Pa."""
        return self._get("HS_PA")

    @pressure_a.setter
    def pressure_a(self, value: float) -> None:
        from fdn_env import kernels as k

        self.state[k.HS_PA] = float(value)

    @property
    def pressure_b(self) -> float:
        """Chamber B pressure, Pa."""
        return self._get("HS_PB")

    @pressure_b.setter
    def pressure_b(self, value: float) -> None:
        from fdn_env import kernels as k

        self.state[k.HS_PB] = float(value)

    @property
    def spool(self) -> float:
        """Spool position, fraction of full opening."""
        return self._get("HS_SPOOL")

    @property
    def torque(self) -> float:
        """Last joint torque, Nm."""
        return self._get("HS_TORQUE")

    @property
    def flows(self) -> tuple[float, float]:
        """Valve flows into chambers A and B in the last step, m³/s."""
        return self._get("HS_QA"), self._get("HS_QB")

    # ---------------------------------------------------------------- geometry
    def length(self, q: float) -> float:
        """Cylinder length l(q) [m] (cylinder) or swept angle s(q - q_nominal) [rad] (rotary)."""
        if self.kind == "rotary":
            return self.sign * (q - self.p.q_nominal)
        return math.sqrt(self.a2b2 - self.two_ab * math.cos(self.p.link_q0 + self.sign * q))

    def moment_arm(self, q: float) -> float:
        """dl/dq: torque per unit actuator force [m] (rotary: ``sign * D_r`` per unit Δp, m³/rad)."""
        if self.kind == "rotary":
            return self.sign * self.area_a
        ang = self.p.link_q0 + self.sign * q
        return self.sign * self.ab2 * math.sin(ang) / math.sqrt(self.a2b2 - self.two_ab * math.cos(ang))

    def piston_position(self, q: float) -> float:
        """Piston position from the retracted end [m] (rotary: swept angle [rad]), clipped to the stroke."""
        if self.kind == "rotary":
            y = self.sign * (q - self.p.q_nominal) + 0.5 * self.p.stroke
        else:
            y = self.length(q) - self.l_ref
        return min(max(y, 0.0), self.p.stroke)

    def chamber_volumes(self, q: float) -> tuple[float, float]:
        """Oil volumes of chambers A and B (hose/dead volume included) at joint angle ``q``, m³."""
        y = self.piston_position(q)
        return self.p.hose_volume + self.area_a * y, self.p.hose_volume + self.area_b * (self.p.stroke - y)

    # ---------------------------------------------------------------- state
    def set_equilibrium(self, q: float, torque: float, pressure_b: float) -> None:
        """Set chamber pressures so the actuator produces ``torque`` [Nm] at ``q`` with ``p_B = pressure_b``."""
        from fdn_env import kernels as k

        if self.kind == "rotary":
            dp = torque / (self.sign * self.area_a)
            pb, pa = pressure_b, pressure_b + dp
            if pa < P_MIN + 0.2e6:
                pa, pb = pressure_b, pressure_b - dp
        else:
            force = torque / self.moment_arm(q)
            pb = pressure_b
            pa = (force + self.area_b * pressure_b) / self.area_a
            if pa < P_MIN + 0.2e6:
                pa = pressure_b
                pb = (self.area_a * pressure_b - force) / self.area_b
        relief = float(self.p.relief)
        if not (P_MIN <= pa <= relief and P_MIN <= pb <= relief):
            raise ValueError(
                f"HydraulicActuator.set_equilibrium: {torque:.1f} Nm at q = {q:.3f} rad needs chamber pressures "
                f"p_A = {pa / 1e6:.2f} MPa, p_B = {pb / 1e6:.2f} MPa, outside [{P_MIN / 1e6:.2f}, "
                f"{relief / 1e6:.2f}] MPa (cavitation, relief); the actuator cannot hold it"
            )
        self.state[:] = 0.0
        self.state[k.HS_PA], self.state[k.HS_PB], self.state[k.HS_TORQUE] = pa, pb, torque

    @property
    def delta_p(self) -> float:
        """Differential pressure p_A - p_B [Pa] (the sensor channel)."""
        return self.pressure_a - self.pressure_b

    def force(self) -> float:
        """Actuator force ``A_A p_A - A_B p_B`` [N] (rotary: ``D_r Δp``, Nm per unit moment arm)."""
        return self.area_a * self.pressure_a - self.area_b * self.pressure_b

    def seal_friction_torque(self, q: float, qdot: float = 0.0) -> float:
        """Seal friction level in joint coordinates [Nm]: pressure-dependent Coulomb friction on a Stribeck curve.

        ``F = (F_0 + c_p (p_A A_A + p_B A_B)) (1 + (k_s - 1) exp(-(v / v_s)^2))`` at rod speed ``v``.
        """
        from fdn_env.kernels import seal_friction

        return float(seal_friction(self.row, self.state, float(q), float(qdot)))

    def hydraulic_stiffness(self, q: float) -> float:
        """Oil-column joint stiffness ``r² β (A_A²/V_A + A_B²/V_B)`` [Nm/rad] at joint angle ``q``."""
        va, vb = self.chamber_volumes(q)
        r = self.moment_arm(q)
        return r * r * self.p.beta * (self.area_a**2 / va + self.area_b**2 / vb) if self.kind == "cylinder" else \
            self.p.beta * self.area_a**2 * (1.0 / va + 1.0 / vb)

    def full_speed(self, q: float, p_supply: float, p_load: float = 0.0) -> float:
        """Joint speed [rad/s] at full valve opening against load pressure ``p_load`` [Pa] (Δp split over the two
        metering edges, symmetric approximation)."""
        edge = max(0.5 * (p_supply - P_TANK - p_load), 0.0)
        flow = self.kv * math.sqrt(edge)
        return flow / (self.area_a * abs(self.moment_arm(q))) if self.kind == "cylinder" else flow / self.area_a

    # ---------------------------------------------------------------- dynamics
    def step(self, command: float, q: float, qdot: float, p_supply: float, h: float) -> float:
        """Advance by ``h`` [s] with valve ``command`` in [-1, 1] at joint state (q [rad], q̇ [rad/s]).

        Returns τ [Nm]."""
        from fdn_env.kernels import hydraulic_step

        return float(hydraulic_step(self.row, self.state, float(command), float(q), float(qdot), float(p_supply),
                                    float(h)))

    def with_params(self, **changes) -> HydraulicActuator:
        """A fresh actuator with some parameters replaced (state not copied)."""
        return HydraulicActuator(replace(self.p, **changes))


def pack_actuators(actuators: Sequence[HydraulicActuator]) -> tuple[np.ndarray, np.ndarray]:
    """Stacked parameters (n, ``kernels.HP_N``) and state (n, ``kernels.HS_N``) of actuators for the tick kernel."""
    return np.stack([a.row for a in actuators]), np.stack([a.state for a in actuators])


def unpack_actuators(hs: np.ndarray, actuators: Sequence[HydraulicActuator]) -> None:
    """Copy stacked state ``hs`` (n, ``kernels.HS_N``) back into the actuator objects."""
    for a, row in zip(actuators, hs, strict=True):
        a.state[:] = row
