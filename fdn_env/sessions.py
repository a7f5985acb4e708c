"""Session parameter randomisation (soft / stiff) and the excavation plan of one episode.

``sample_session(session, rng, overrides)`` draws everything that differs between episodes: block material (the
``stiff`` block is ≈3× stronger), the operator's feed (soft ≈1.5 mm/s, stiff ≈0.45 mm/s), plunge depth ``d_z`` and
traverse length ``d_x``, hydraulic parameters (bulk modulus, supply, friction, leakage, valve bandwidth and dead band),
link masses, sensor imperfections and the block pose.

Drum (drawn right after the tool): ``n_strips`` kerf strips ``U{5..7}`` cut by ``lacing`` ``U{5..7}`` picks per
revolution each, pick spacing error ``U(0.01, 0.05)`` rad and tip runout ``U(0.20, 0.50)`` mm; per-pass force-gain
CoV ``pass_cov`` (soft ``U(0.22, 0.30)``, stiff ``U(0.18, 0.26)``; rock-cutting heterogeneity between repeated
cuts, Roxborough: typically 20 %) — see :mod:`fdn_env.grinding` and ``docs/physics_parameters.md`` for every
range's source class. Overrides (flat keys, see :data:`OVERRIDE_KEYS`) pin any of them, e.g.
``{"feed": 1e-3, "d_z": 0.012, "start": "slot", "seconds": 20}``.

Start modes: ``"above"`` (full episodes: the drum starts above the surface near the block's +x end, approaches,
plunges, traverses −x, retracts) and ``"slot"`` (short episodes: the drum starts at depth inside a slot cut by an
earlier pass, ``slot_gap`` (``U(0, 0.3)`` mm) behind the slot's end wall, so the picks meet the wall within a
fraction of a second of moving forward).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from fdn_env.grinding import MaterialParams, ToolParams
from fdn_env.hydraulics import ActuatorParams, SupplyParams, default_actuator_params
from fdn_env.sensors import SensorParams

__all__ = ["SESSIONS", "OVERRIDE_KEYS", "EpisodePlan", "SessionParams", "sample_session"]

SESSIONS = ("soft", "stiff")
#: bounds on the nominal (pause-free) duration of plan-driven episodes, s
MIN_PLAN_S = 160.0
MAX_PLAN_S = 540.0

#: flat override keys accepted by :func:`sample_session` (and ``GrindingSimulator.reset(params=...)``)
OVERRIDE_KEYS = (
    "feed", "d_z", "d_x", "plunge_rate", "start", "seconds", "static_s", "strength_scale", "pass_cov",
    "n_strips", "lacing", "supply_pressure", "supply_ripple", "beta", "pause_rate", "force_limit",
    "jitter_cov", "block_offset_x", "block_offset_z", "x_start", "process_damping", "flank_damping",
    "clearance_angle", "slot_gap", "plunge_force", "entry",
)


@dataclass(frozen=True)
class EpisodePlan:
    """What the operator intends to do in one episode (SI units, drum centre in the base frame).

    Attributes:
        start: "above" or "slot".
        static_s: non-contact static phase at the start, s.
        x_start: drum-centre x where the cut begins, m.  d_x: traverse length along −x, m.  d_z: target depth, m.
        feed: traverse feed speed, m/s.  plunge_rate: plunge speed, m/s.  approach_gap: start height above
            the surface (start "above"), m.  slot_gap: start gap between the picks and the slot's end wall
            (start "slot"), m.  retract_s: retract phase duration, s.  hold_end_s: final static hold, s.
        pause_rate: pauses per second of traverse.  pause_s: (lo, hi) pause duration, s.
        jitter_cov: CoV of the joystick speed segments.  segment_s: (lo, hi) segment duration, s.
        force_limit: force reflex threshold, N.  seconds: total duration override (None: follow the plan).
        plunge_force: force-paced plunge set-point, N (None: plunge at ``plunge_rate`` whatever the load). When
            set, the operator slows the plunge below ``plunge_rate`` so the felt contact force stays near it (see
            :class:`fdn_env.operator.ScriptedOperator`); ``plunge_rate`` is then the plunge's top speed.
        plunge_adapt_s: time constant of that pacing, s (a human's feed correction, 0.5–2 s).
        entry: how the cut starts from above: "plunge" (sink vertically to ``d_z``, then traverse) or "ramp" (sink
            at ``plunge_rate`` while already feeding at ``feed``, the "−x and −z" entry of milling practice; the
            ramp's x travel counts towards ``d_x``).
    """

    start: str = "above"
    static_s: float = 5.0
    x_start: float = 1.00
    d_x: float = 0.18
    d_z: float = 0.013
    feed: float = 1.5e-3
    plunge_rate: float = 0.8e-3
    approach_gap: float = 0.012
    slot_gap: float = 0.2e-3
    retract_s: float = 6.0
    hold_end_s: float = 2.0
    pause_rate: float = 0.02
    pause_s: tuple[float, float] = (0.5, 4.0)
    jitter_cov: float = 0.2
    segment_s: tuple[float, float] = (0.3, 3.0)
    force_limit: float = 600.0
    seconds: float | None = None
    plunge_force: float | None = None
    plunge_adapt_s: float = 1.0
    entry: str = "plunge"

    def nominal_duration_s(self) -> float:
        """Planned duration without pauses/reflexes, s."""
        if self.seconds is not None:
            return float(self.seconds)
        approach = self.approach_gap / 3e-3 + 1.0 if self.start == "above" else 0.0
        plunge = self.d_z / self.plunge_rate if self.start == "above" else 0.0
        if self.entry == "ramp":  # the sink overlaps the traverse: the cut lasts as long as the longer of the two
            return self.static_s + approach + max(plunge, self.d_x / self.feed) + self.retract_s + self.hold_end_s
        return self.static_s + approach + plunge + self.d_x / self.feed + self.retract_s + self.hold_end_s

    def __post_init__(self):
        if self.entry not in ("plunge", "ramp"):
            raise ValueError(f"EpisodePlan.entry must be 'plunge' or 'ramp', got {self.entry!r}")
        if self.plunge_force is not None and not self.plunge_force > 0.0:
            raise ValueError(f"EpisodePlan.plunge_force must be > 0 N or None, got {self.plunge_force!r}")
        if not self.plunge_adapt_s > 0.0:
            raise ValueError(f"EpisodePlan.plunge_adapt_s must be > 0 s, got {self.plunge_adapt_s!r}")

    def as_dict(self) -> dict:
        """JSON-serialisable plan."""
        d = asdict(self)
        d["pause_s"] = list(self.pause_s)
        d["segment_s"] = list(self.segment_s)
        # the entry options are written only when used, so a default plan's metadata (and the episode file) is
        # byte-identical to one written before they existed
        for key, default in (("plunge_force", None), ("plunge_adapt_s", 1.0), ("entry", "plunge")):
            if d[key] == default:
                del d[key]
        return d


@dataclass(frozen=True)
class SessionParams:
    """All randomised parameters of one episode."""

    session: str
    material: MaterialParams
    tool: ToolParams
    actuators: tuple[ActuatorParams, ActuatorParams, ActuatorParams]
    supply: SupplyParams
    sensors: SensorParams
    plan: EpisodePlan
    mass_scale: tuple[float, ...] = (1.0,) * 7
    block_offset: tuple[float, float] = (0.0, 0.0)
    hold_gain_scale: float = 1.0
    operator_seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict:
        """JSON-serialisable summary (what goes into the episode metadata)."""
        return {
            "session": self.session,
            "material": self.material.as_dict(),
            "tool": self.tool.as_dict(),
            "actuators": {f"J{j + 2}": a.as_dict() for j, a in enumerate(self.actuators)},
            "supply": self.supply.as_dict(),
            "sensors": self.sensors.as_dict(),
            "plan": self.plan.as_dict(),
            "mass_scale": list(self.mass_scale),
            "block_offset": list(self.block_offset),
        }


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def sample_session(session: str, rng: np.random.Generator, overrides: dict | None = None) -> SessionParams:
    """Draw the parameters of one ``session`` episode ("soft" | "stiff") from ``rng``; apply ``overrides``."""
    if session not in SESSIONS:
        raise ValueError(f"sample_session: session must be one of {SESSIONS}, got {session!r}")
    ov = dict(overrides or {})
    unknown = sorted(set(ov) - set(OVERRIDE_KEYS))
    if unknown:
        raise ValueError(f"sample_session: unknown override keys {unknown}; accepted: {list(OVERRIDE_KEYS)}")
    soft = session == "soft"

    # ---- material and tool (source classes: docs/physics_parameters.md)
    strength = 1.0 * math.exp(rng.normal(0.0, 0.08)) if soft else _u(rng, 2.7, 3.3)
    material = MaterialParams(
        strength_scale=float(ov.get("strength_scale", strength)),
        kc=16.0e6 * _u(rng, 0.9, 1.1),
        mc=_u(rng, 0.3, 0.4),
        kte=300.0 * _u(rng, 0.8, 1.2),
        kr=_u(rng, 0.5, 0.7),
        ka=_u(rng, 0.1, 0.2),
        edge_radius=_u(rng, 10e-6, 30e-6),
        process_damping=float(ov.get("process_damping", 1.0e6 * _u(rng, 0.7, 1.4))),
        flank_damping=float(ov.get("flank_damping", 2.0e6)),
        clearance_angle=float(ov.get("clearance_angle", _u(rng, 0.07, 0.14))),
        pass_cov=float(ov.get("pass_cov", _u(rng, 0.22, 0.30) if soft else _u(rng, 0.18, 0.26))),
        field_cov=_u(rng, 0.05, 0.10),  # cast-gypsum UCS scatter within one block: CoV 5-10 % (lab test series)
        field_corr_m=_u(rng, 0.010, 0.030),
        fine_cov=_u(rng, 0.05, 0.15),
        fine_corr_m=_u(rng, 0.5e-3, 2.0e-3),
    )
    tool = ToolParams(
        radius=0.075 * _u(rng, 0.99, 1.01),
        n_strips=int(ov.get("n_strips", int(rng.integers(5, 8)))),
        lacing=int(ov.get("lacing", int(rng.integers(5, 8)))),
        runout=_u(rng, 0.20e-3, 0.50e-3),
        pitch_jitter=_u(rng, 0.01, 0.05),
        speed_cov=_u(rng, 0.02, 0.05),
        speed_corr_s=_u(rng, 0.2, 1.0),
        slip=_u(rng, 0.02, 0.05),
        torque_ref=_u(rng, 35.0, 45.0),
    )

    # ---- hydraulics
    beta = float(ov.get("beta", _u(rng, 0.7e9, 1.2e9)))
    acts = []
    for a in default_actuator_params():
        acts.append(
            replace(
                a,
                beta=beta * _u(rng, 0.95, 1.05),
                hose_volume=a.hose_volume * _u(rng, 0.8, 1.25),
                leakage=a.leakage * _u(rng, 0.5, 2.0),
                tau_spool=a.tau_spool * _u(rng, 0.75, 1.3),
                deadband=_u(rng, 0.01, 0.04),
                coulomb_force=a.coulomb_force * _u(rng, 0.7, 1.3),
                viscous=a.viscous * _u(rng, 0.7, 1.3),
                q_nom=a.q_nom * _u(rng, 0.9, 1.1),
            )
        )
    supply = SupplyParams(
        pressure=float(ov.get("supply_pressure", _u(rng, 16e6, 21e6))),
        ripple=float(ov.get("supply_ripple", _u(rng, 0.0, 0.02))),
        ripple_hz=_u(rng, 200.0, 250.0),
    )
    sensors = SensorParams(
        dp_noise_std=_u(rng, 0.01e6, 0.02e6),
        dp_bandwidth_hz=_u(rng, 200.0, 500.0),
        ft_bias_frac=_u(rng, 0.001, 0.005),
        ft_noise_frac=_u(rng, 0.0002, 0.0004),
    )

    # ---- plan
    seconds = ov.get("seconds")
    start = ov.get("start", "slot" if (seconds is not None and float(seconds) < 120.0) else "above")
    if start not in ("above", "slot"):
        raise ValueError(f"sample_session: start must be 'above' or 'slot', got {start!r}")
    feed = float(ov.get("feed", (rng.normal(1.5e-3, 0.12e-3) if soft else rng.normal(0.46e-3, 0.05e-3))))
    feed = max(feed, 0.1e-3)
    d_z = float(ov.get("d_z", _u(rng, 0.0110, 0.0145)))
    d_x = float(ov.get("d_x", _u(rng, 0.155, 0.215) if soft else _u(rng, 0.145, 0.225)))
    static_default = 5.0 if seconds is None else float(np.clip(0.3 * float(seconds), 1.0, 3.5))
    plan = EpisodePlan(
        start=start,
        static_s=float(ov.get("static_s", static_default if seconds is not None else _u(rng, 4.0, 6.0))),
        x_start=float(ov.get("x_start", 1.00 + _u(rng, -0.01, 0.01))),
        d_x=d_x,
        d_z=d_z,
        feed=feed,
        plunge_rate=float(ov.get("plunge_rate", _u(rng, 0.4e-3, 0.7e-3) if soft else _u(rng, 0.3e-3, 0.45e-3))),
        approach_gap=_u(rng, 0.008, 0.015),
        slot_gap=float(ov.get("slot_gap", _u(rng, 0.0, 0.3e-3))),
        retract_s=_u(rng, 5.0, 8.0) if seconds is None else float(np.clip(0.1 * float(seconds), 0.5, 3.0)),
        hold_end_s=_u(rng, 1.5, 3.0) if seconds is None else 0.0,
        pause_rate=float(ov.get("pause_rate", 0.03 if soft else 0.015)),
        jitter_cov=float(ov.get("jitter_cov", 0.2)),
        force_limit=float(ov.get("force_limit", _u(rng, 550.0, 680.0))),
        plunge_force=None if ov.get("plunge_force") is None else float(ov["plunge_force"]),
        entry=str(ov.get("entry", "plunge")),
        seconds=None if seconds is None else float(seconds),
    )
    if seconds is None:  # keep plan-driven episodes within the paper's 150-600 s
        nominal = plan.nominal_duration_s()
        if nominal > MAX_PLAN_S and "d_x" not in ov:
            plan = replace(plan, d_x=max(plan.d_x - (nominal - MAX_PLAN_S) * plan.feed, 0.05))
        elif nominal < MIN_PLAN_S:
            plan = replace(plan, hold_end_s=plan.hold_end_s + (MIN_PLAN_S - nominal))
    mass_scale = tuple(float(x) for x in rng.uniform(0.92, 1.08, 7))
    block_offset = (
        float(ov.get("block_offset_x", _u(rng, -0.005, 0.005))),
        float(ov.get("block_offset_z", _u(rng, -0.005, 0.005))),
    )
    hold_gain_scale = _u(rng, 0.8, 1.2)
    operator_seed = int(rng.integers(0, 2**31 - 1))
    return SessionParams(
        session=session,
        material=material,
        tool=tool,
        actuators=tuple(acts),
        supply=supply,
        sensors=sensors,
        plan=plan,
        mass_scale=mass_scale,
        block_offset=block_offset,
        hold_gain_scale=hold_gain_scale,
        operator_seed=operator_seed,
    )
