"""The grinding simulator: MuJoCo arm + hydraulics + grinding at the physics rate, sensors at 100 Hz.

One :meth:`GrindingSimulator.step` is one 10 ms control tick: ``n_sub`` (10) physics steps of 1 ms, each

1. hydraulics of J2–J4 (valve command held over the tick) → joint torques into ``qfrc_applied``;
2. grinding at the current drum pose → cutting wrench into ``xfrc_applied`` of the grinder body (so the wrist F/T
   sensor, the joint motion and the chamber pressures all feel it);
3. ``mj_step`` (implicitfast), then the 1 kHz F/T, Δp, holding torques and true wrench go into the anti-alias
   decimator.

Then the 100 Hz readings get their sensor imperfections (``fdn_env.sensors``), and a fresh :class:`SimStep` is
returned. Seal friction is MuJoCo joint ``frictionloss`` (updated each tick from the chamber pressures) and
``damping``. J1, J5, J6 are held by stiff position servos; their "Δp" is the holding torque over a nominal
displacement plus transducer noise.

Performance: a whole tick (the ``n_sub`` physics steps, ``mj_step`` included, then decimation, seal friction and the
sample's truths) is one compiled call, :func:`fdn_env.kernels.tick`; ``mj_step`` is reached through its C entry point
in the MuJoCo library (a Python loop around ``mujoco.mj_step`` is the fallback). MuJoCo collision detection is
disabled (no geom pair of the model can collide; the cutting contact is the grinding model's).

Sign convention of the true wrench: ``wrench_true_base`` is the cutting wrench as the F/T sensor reports it (the
reaction, ``-F_contact`` and ``-(p_contact - o_sensor) × F_contact``), in the base frame, about the sensor origin —
i.e. what the processed sensor reading (rotated to base, static offset removed) should equal.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from typing import Any

import mujoco
import numpy as np

from estimator.episodes import DEFAULT_U_KIND
from fdn_env import kernels as _k
from fdn_env.arm_model import ArmGeometry, build_model, planar_forward, planar_inverse
from fdn_env.grinding import DRUM_PATHS, GrindingModel
from fdn_env.hydraulics import HydraulicActuator, pack_actuators, unpack_actuators
from fdn_env.sensors import Decimator, SensorSuite
from fdn_env.sessions import SessionParams, sample_session

__all__ = ["SimConfig", "SimStep", "GrindingSimulator", "ACTUATION_SIGNALS", "DRUM_POSITIONS", "U_KINDS"]

#: what the J2–J4 pressure channels can report (``SimConfig.actuation_signal``)
ACTUATION_SIGNALS = ("differential", "load")
#: which pose of the drum centre the cutting kernel takes for a physics step (``SimConfig.drum_position``)
DRUM_POSITIONS = ("previous", "current")
#: the episode metadata's ``u_kind`` for each
U_KINDS = {"differential": DEFAULT_U_KIND, "load": "load_pressure_pa"}

_N_CH = 18  # decimated channels: ft (6), dp J2-J4 (3), hold torque J1/J5/J6 (3), contact wrench at drum (6)


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings.

    Attributes:
        physics_dt: physics step, s (1 ms).  control_dt: control/sensor period, s (10 ms).
        geometry: arm/block geometry.  preroll_s: settling time run inside ``reset`` before t = 0, s.
        max_joint_speed: divergence threshold, rad/s.
        ik_damping: damped-least-squares λ of the tool-velocity IK.
        position_gain: joint position-loop gain of the valve mapping, 1/s.  velocity_gain: joint velocity-error
            gain (fraction of the valve's velocity gain).  max_ref_error: anti-windup bound on the reference, rad.
        deadband_blend: joint error over which the valve dead-band inverse is blended in, rad (a continuous
            inverse: a servo at rest on its reference does not bang between ± dead band).
        drum_path: where the cutting quadrature puts the drum centre within a physics step
            (:data:`fdn_env.grinding.DRUM_PATHS`): ``"hold"`` (the default: at its step-start position) or
            ``"linear"`` (along its last-step velocity; the tip path is continuous and the cutting figures converge
            faster in ``physics_dt``: README, "Step-size convergence").
        drum_position: the drum centre the cut starts each physics step from (:data:`DRUM_POSITIONS`).
            ``"current"`` (the default since session 18) is the step's own pose. ``"previous"`` is MuJoCo's
            ``site_xpos`` as read after ``mj_step``: the pose *before* that step integrated, one physics step
            (0.05–0.3 mm at the drum's vibration speeds) behind the arm. That delay sits inside the regenerative and
            damping loops and makes the stiff cut's force depend on ``physics_dt`` (README, "Step-size
            convergence"); it is kept, bit for bit, because the README's figures measured before the fix name it.
            The recorded ``SimStep.tool_position`` and the ``contact`` / ``depth`` flags take the same pose.
        actuation_signal: what the J2–J4 pressure channels ``u`` report: ``"differential"`` (Δp = p_A − p_B, the
            paper's differential-pressure transducers) or ``"load"`` (the load pressure p_A − (A_B/A_A) p_B = F/A_A
            from two chamber transducers; equal to Δp for the vane wrist). Δp alone does not give an asymmetric
            cylinder's force — the chamber-pressure level enters with A_A − A_B — which the load pressure does.
    """

    physics_dt: float = 0.001
    control_dt: float = 0.01
    geometry: ArmGeometry = field(default_factory=ArmGeometry)
    preroll_s: float = 0.5
    max_joint_speed: float = 3.0
    ik_damping: float = 0.02
    position_gain: float = 5.0
    velocity_gain: float = 0.0
    max_ref_error: float = 0.02
    deadband_blend: float = 1e-3
    actuation_signal: str = "differential"
    drum_path: str = "hold"
    drum_position: str = "current"

    def __post_init__(self) -> None:
        if self.drum_path not in DRUM_PATHS:
            raise ValueError(f"SimConfig.drum_path must be one of {DRUM_PATHS}, got {self.drum_path!r}")
        if self.drum_position not in DRUM_POSITIONS:
            raise ValueError(f"SimConfig.drum_position must be one of {DRUM_POSITIONS}, got {self.drum_position!r}")
        if self.actuation_signal not in ACTUATION_SIGNALS:
            raise ValueError(f"SimConfig.actuation_signal must be one of {ACTUATION_SIGNALS}, "
                             f"got {self.actuation_signal!r}")
        g = self.geometry
        stops = isinstance(g, ArmGeometry) and (g.mount_travel > 0.0 or g.mount_tilt > 0.0)
        if stops and g.mount_stop_s < 2.0 * self.physics_dt:  # MuJoCo would clamp it: the stop would follow h
            raise ValueError(f"SimConfig: geometry.mount_stop_s ({g.mount_stop_s} s) must be >= 2 x physics_dt "
                             f"({self.physics_dt} s)")

    @classmethod
    def overrides_from_json(cls, text: str) -> dict[str, Any]:
        """Field overrides from a JSON object (a command line's ``--sim-config``), checked by building the config.

        Raises:
            ValueError: ``text`` is not JSON, not an object, or names an unknown field or a bad value (the message
                says which).
        """
        try:
            overrides = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"SimConfig overrides must be a JSON object, got {text!r}: {exc}") from None
        if not isinstance(overrides, dict):
            raise ValueError(f"SimConfig overrides must be a JSON object, got {text!r}")
        try:
            cls.from_any(overrides)
        except TypeError as exc:  # a dataclass field given a value of the wrong kind
            raise ValueError(f"SimConfig overrides {text!r}: {exc}") from None
        return overrides

    @classmethod
    def from_any(cls, config: SimConfig | dict | None) -> SimConfig:
        """Build from ``None`` (defaults), a ``SimConfig`` or a dict of field values."""
        if config is None:
            return cls()
        if isinstance(config, SimConfig):
            return config
        if not isinstance(config, dict):
            raise TypeError(f"SimConfig.from_any: expected None, SimConfig or dict, got {type(config).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(config) - names)
        if unknown:
            raise ValueError(f"SimConfig: unknown keys {unknown}; accepted: {sorted(names)}")
        cfg = dict(config)
        if isinstance(cfg.get("geometry"), dict):
            cfg["geometry"] = ArmGeometry(**cfg["geometry"])
        out = cls(**cfg)
        n_sub = out.control_dt / out.physics_dt
        if out.physics_dt <= 0 or abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
            raise ValueError(
                f"SimConfig: control_dt ({out.control_dt}) must be an integer multiple of physics_dt ({out.physics_dt})"
            )
        return out


@dataclass
class SimStep:
    """One 100 Hz sample (all arrays fresh, float64, SI units).

    Attributes:
        t: time since reset, s.  q: (6,) encoder readings, rad.  dp: (6,) Δp readings, Pa.
        ft_raw: (6,) F/T reading in the sensor frame (N, Nm).  sensor_rotation: (3, 3) base <- sensor.
        sensor_position: (3,) sensor origin in base, m.  wrench_true_base: (6,) true cutting wrench as the sensor
        would report it, base frame, about the sensor origin.  contact: drum engaged with the material.
        removed_volume: cumulative, m³.  depth: drum bottom below the original surface, m.
        tool_position: (3,) drum centre in base, m.  qvel: (6,) true joint velocities, rad/s.
        diverged: physics diverged (values frozen at the last finite state).
        tool_pitch: tool pitch q2 + q3 + q4, rad.  valve: (3,) valve command applied over the tick.
    """

    t: float
    q: np.ndarray
    dp: np.ndarray
    ft_raw: np.ndarray
    sensor_rotation: np.ndarray
    sensor_position: np.ndarray
    wrench_true_base: np.ndarray
    contact: bool
    removed_volume: float
    depth: float
    tool_position: np.ndarray
    qvel: np.ndarray
    diverged: bool = False
    tool_pitch: float = 0.0
    valve: np.ndarray = field(default_factory=lambda: np.zeros(3))


_MASS_BODIES = ("link1", "link2", "link3", "link4", "link5", "link6", "grinder")


class GrindingSimulator:
    """Hydraulic grinding arm simulator (see the module docstring). Call :meth:`reset` first.

    Args:
        config: :class:`SimConfig`, a dict of its fields, or None.
    """

    def __init__(self, config: SimConfig | dict | None = None):
        self.config = SimConfig.from_any(config)
        cfg = self.config
        self.geometry = cfg.geometry
        self.model = build_model(self.geometry)
        self.model.opt.timestep = cfg.physics_dt
        if self.model.npair == 0 and (not np.any(self.model.geom_contype) or not np.any(self.model.geom_conaffinity)):
            # no geom pair can ever touch (cutting contact is the grinding model's): skip collision detection
            # (identical results, ~1 µs per physics step)
            self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.data = mujoco.MjData(self.model)
        self.dt = float(cfg.control_dt)
        self.n_sub = int(round(cfg.control_dt / cfg.physics_dt))
        m = self.model
        self._gid = m.body("grinder").id
        self._block_id = m.body("block").id
        self._ft_sid = m.site("ft").id
        self._drum_sid = m.site("drum_center").id
        self._hfield_id = m.hfield("block_surface").id
        self._mass_ids = [m.body(n).id for n in _MASS_BODIES]
        self._pristine = {
            "body_mass": m.body_mass.copy(),
            "body_inertia": m.body_inertia.copy(),
            "body_pos": m.body_pos.copy(),
            "dof_damping": m.dof_damping.copy(),
            "dof_frictionloss": m.dof_frictionloss.copy(),
            "actuator_gainprm": m.actuator_gainprm.copy(),
            "actuator_biasprm": m.actuator_biasprm.copy(),
            "hfield_data": m.hfield_data.copy(),
        }
        g = self.geometry
        self.grinding = GrindingModel(g.block_x0, g.block_x1 - g.block_x0, g.block_top, g.block_half_y,
                                      drum_path=cfg.drum_path)
        self.decimator = Decimator(_N_CH, 1.0 / cfg.physics_dt)
        self._xdp = np.zeros(3)  # Δp transducer outputs (first-order lag state), Pa
        self._jac = np.zeros((3, self.model.nv))  # drum-site Jacobian (tick start; read by the tick)
        self._jac_sol = np.zeros((3, self.model.nv))
        self._app_scratch = np.zeros((3, 3))
        self.session_params: SessionParams | None = None
        self._actuators: list[HydraulicActuator] = []
        self._actuators_stale = False  # the packed state ``_hs`` is newer than the actuator objects
        self._last: SimStep | None = None
        self._diverged = False
        self.t = 0.0
        self._ids = np.array([self._gid, self._drum_sid, self._ft_sid], dtype=np.int64)
        self._ss = np.zeros(_k.SS_N)
        self._ss[_k.SS_H] = cfg.physics_dt
        self._ss[_k.SS_DRUM_CURRENT] = float(cfg.drum_position == "current")
        self._ss[_k.SS_MAX_QVEL] = cfg.max_joint_speed
        self._out = np.zeros(_k.OUT_N)
        # valve mapping parameters and state (joint reference, valve gain, dead-band compensation), packed
        vm = self._vm = np.zeros(_k.VM_N)
        g = self.geometry
        vm[_k.VM_L2], vm[_k.VM_L3], vm[_k.VM_TL] = g.upper_arm, g.forearm, g.tool_length
        vm[_k.VM_LAM2] = cfg.ik_damping**2
        vm[_k.VM_MAX_REF_ERR] = cfg.max_ref_error
        vm[_k.VM_POS_GAIN] = cfg.position_gain
        vm[_k.VM_VEL_GAIN] = cfg.velocity_gain
        vm[_k.VM_DT] = self.dt
        vm[_k.VM_BLEND] = cfg.deadband_blend
        self._ik_active = False
        self._ik_flag = False
        self._bind_native()

    # ------------------------------------------------------------------ native bindings, pickling
    #: attributes that point into memory another object owns (MuJoCo's buffers, the packed ``_vm``): made by
    #: :meth:`_bind_native`, never pickled or deep-copied (a copy would point at the original's memory or turn a
    #: view into an unrelated copy)
    _NATIVE_ATTRS = ("_mj_fn", "_m_addr", "_d_addr", "_mj_views", "_qref", "_valve_gain", "_db_comp")

    def _bind_native(self) -> None:
        """(Re)create every raw address and persistent view, from ``model``, ``data`` and ``_vm``.

        Called at the end of ``__init__`` and by ``__setstate__`` (unpickling, ``copy.deepcopy``), so a copied
        simulator drives its own MuJoCo buffers and its own packed valve-mapping state.
        """
        m, d, vm = self.model, self.data, self._vm
        # compiled tick: mj_step through its C entry point (0: fall back to a Python loop around mujoco.mj_step)
        self._mj_fn = _k.mj_step_address()
        self._m_addr = int(m._address)
        self._d_addr = int(d._address)
        # persistent views of the MuJoCo buffers the tick kernel reads and writes
        self._mj_views = (d.qpos, d.qvel, d.qfrc_applied, d.xfrc_applied, d.site_xpos, d.xipos, d.sensordata,
                          d.actuator_force, m.dof_frictionloss, self._jac)
        # valve-mapping state inside the packed parameters (joint reference, valve gain, dead-band compensation)
        self._qref = vm[_k.VM_QREF:_k.VM_QREF + 3]
        self._valve_gain = vm[_k.VM_GAIN:_k.VM_GAIN + 3]
        self._db_comp = vm[_k.VM_DB:_k.VM_DB + 3]

    def __getstate__(self) -> dict[str, Any]:
        """Picklable state: everything but the native bindings (MuJoCo model and data pickle themselves)."""
        state = self.__dict__.copy()
        for name in self._NATIVE_ATTRS:
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`__getstate__`; the data is re-tied to this copy's model, then the bindings rebuilt."""
        self.__dict__.update(state)
        # an unpickled MjData carries its own copy of the model: move its full state onto data of ``self.model``
        data = mujoco.MjData(self.model)
        mujoco.mj_copyData(data, self.model, self.data)
        self.data = data
        self._bind_native()

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int, session: str = "soft", params: dict[str, Any] | None = None) -> SimStep:
        """Randomise an episode of ``session`` from ``seed``, restore the block and settle the arm; returns t = 0.

        Args:
            seed: integer seed; the same seed (and params) gives a bitwise-identical episode.
            session: "soft" or "stiff".
            params: flat overrides (see ``fdn_env.sessions.OVERRIDE_KEYS``), e.g. ``{"start": "slot"}``.
        """
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise TypeError(f"GrindingSimulator.reset: seed must be an int, got {type(seed).__name__}")
        seed = int(seed)
        root = np.random.SeedSequence(seed)
        s_sess, s_sens, s_grind, s_init = root.spawn(4)
        sp = sample_session(session, np.random.default_rng(s_sess), params)
        self.session_params = sp
        self.seed = seed
        m, d = self.model, self.data
        for name, value in self._pristine.items():
            getattr(m, name)[...] = value
        for bid, scale in zip(self._mass_ids, sp.mass_scale, strict=True):
            m.body_mass[bid] *= scale
            m.body_inertia[bid] *= scale
        ox, oz = sp.block_offset
        m.body_pos[self._block_id, 0] += ox
        m.body_pos[self._block_id, 2] += oz
        m.actuator_gainprm[:, 0] *= sp.hold_gain_scale
        m.actuator_biasprm[:, 1:3] *= sp.hold_gain_scale
        mujoco.mj_resetData(m, d)

        # hydraulics
        self.actuators = [HydraulicActuator(a) for a in sp.actuators]
        for j, a in enumerate(self.actuators):
            m.dof_damping[1 + j] = a.p.viscous
        self.supply = sp.supply

        # initial pose and block
        plan = sp.plan
        g = self.geometry
        R = sp.tool.radius
        top = g.block_top + oz
        precut = None
        if plan.start == "slot":
            cz0 = top - plan.d_z + R + 0.4e-3
            gap = plan.slot_gap
            cx0 = plan.x_start
            precut = (cx0 + 0.08, cx0 - gap, cz0 - 0.4e-3)
        else:
            cx0 = plan.x_start
            cz0 = top + R + plan.approach_gap
        self.grinding.reset(sp.material, sp.tool, seed=int(s_grind.generate_state(1)[0]), offset_x=ox,
                            offset_z=oz, precut=precut)
        q0 = self._settled_pose(cx0, cz0)
        d.ctrl[:] = [q0[0], q0[4], q0[5]]
        init_rng = np.random.default_rng(s_init)
        bias = d.qfrc_bias.copy()
        for j, a in enumerate(self.actuators):
            p_b = float(init_rng.uniform(0.2, 0.35)) * sp.supply.pressure
            a.set_equilibrium(float(q0[1 + j]), float(bias[1 + j]), p_b)
        self._hp, self._hs = pack_actuators(self.actuators)
        ss = self._ss
        ss[_k.SS_T_PHYS] = 0.0
        ss[_k.SS_PS] = sp.supply.pressure
        ss[_k.SS_RIPPLE] = sp.supply.ripple
        ss[_k.SS_RIPPLE_HZ] = sp.supply.ripple_hz
        ss[_k.SS_HOLD_DISP] = sp.sensors.hold_displacement
        self.sensors = SensorSuite(sp.sensors, np.random.default_rng(s_sens))
        # valve mapping state (operator "feel" of the valve gain and dead band)
        self._qref[:] = q0[1:4]
        self._ik_active = False
        self._ik_flag = False
        self._valve_gain[:] = np.array([self._joint_speed_per_command(j) for j in range(3)])
        self._valve_gain *= init_rng.uniform(0.85, 1.15, 3)
        self._db_comp[:] = np.array([a.deadband for a in self.actuators]) * init_rng.uniform(0.95, 1.1, 3)
        self._valve = np.zeros(3)
        self._diverged = False
        self._update_friction()
        # settle (not recorded)
        self.decimator.state[:] = 0.0
        coef = self.pressure_b_coefficients()
        self._ss[_k.SS_PB_COEF:_k.SS_PB_COEF + 3] = coef
        self._xdp[:] = [a.pressure_a - c * a.pressure_b for a, c in zip(self.actuators, coef, strict=True)]
        self._ss[_k.SS_DP_ALPHA] = -math.expm1(-2.0 * math.pi * sp.sensors.dp_bandwidth_hz * self.config.physics_dt)
        n_pre = int(round(self.config.preroll_s / self.dt))
        self._out[_k.OUT_DRUM:_k.OUT_DRUM + 3] = d.site_xpos[self._drum_sid]  # the settled pose (no pre-roll)
        for _ in range(n_pre):
            self._advance(self.tool_velocity_to_valve(np.zeros(2)))
        self._removed0 = self.grinding.removed_volume  # pre-cut slot volume is not counted
        self.t = 0.0
        self._last = self._make_step()
        return self._copy_step(self._last)

    @property
    def actuators(self) -> list[HydraulicActuator]:
        """The J2–J4 actuators, their state synchronised with the compiled tick's packed state on access."""
        if self._actuators_stale:
            unpack_actuators(self._hs, self._actuators)
            self._actuators_stale = False
        return self._actuators

    @actuators.setter
    def actuators(self, value: list[HydraulicActuator]) -> None:
        self._actuators = value
        self._actuators_stale = False

    @property
    def u_kind(self) -> str:
        """What the pressure channels ``SimStep.dp`` (an estimator's ``u``) are: an episode's ``u_kind``."""
        return U_KINDS[self.config.actuation_signal]

    def pressure_b_coefficients(self) -> np.ndarray:
        """(3,) coefficients c of the J2–J4 pressure channels ``u = p_A − c p_B``: 1 for Δp
        (``actuation_signal="differential"``), A_B / A_A for the load pressure (1 for the vane wrist)."""
        if self.config.actuation_signal == "differential":
            return np.ones(3)
        return np.array([a.area_b / a.area_a for a in self.actuators])

    def _joint_speed_per_command(self, j: int) -> float:
        """Approximate joint speed [rad/s] per unit (post dead band) valve opening at the current pose (signed)."""
        a = self.actuators[j]
        dp_valve = 0.5 * (self.supply.pressure - 2.0e6)
        flow = a.kv * math.sqrt(max(dp_valve, 1e5))
        q = float(self.data.qpos[1 + j])
        return flow / (a.area_a * a.moment_arm(q)) if a.kind == "cylinder" else flow / (a.sign * a.area_a)

    # ------------------------------------------------------------------ control helpers
    def tool_velocity_to_valve(self, v_xz: np.ndarray, pitch_rate: float = 0.0) -> np.ndarray:
        """Valve commands (3,) in [-1, 1] for J2–J4 realising a drum-centre velocity ``v_xz`` [m/s] (x, z).

        Damped least-squares IK of the planar (x, z, pitch) Jacobian gives desired joint rates (scaled down
        uniformly when one would exceed the valve's reach, so the direction is kept); a P(I) joint loop — a
        proportional term on the integrated joint reference (the integral of the joint-velocity error,
        anti-windup bounded) plus a feed-forward through the (imperfectly known) valve gain and dead band — turns
        them into valve commands. Call once per tick, before :meth:`step`; ticks without a call reset the
        reference to the current pose. The joint-rate cap (0.8 × the believed valve gain beyond the dead band)
        allows ≈ 0.25 m/s of drum speed along x at 18 MPa supply (full valve opening: ≈ 0.35 m/s); the
        ``Grinding-v0`` tool-velocity actions stay far below that, at most ``max_tool_speed`` (default 0.01 m/s)
        per axis.

        Args:
            v_xz: (2,) drum-centre velocity in base x and z, m/s.
            pitch_rate: tool pitch rate, rad/s.

        Returns:
            (3,) valve commands for J2, J3, J4 (fresh array).
        """
        v = np.asarray(v_xz, dtype=float).reshape(-1)
        if v.shape != (2,):
            raise ValueError(f"tool_velocity_to_valve: v_xz must be a finite (2,) array, got {v_xz!r}")
        v0, v1, pr = float(v[0]), float(v[1]), float(pitch_rate)
        if not (math.isfinite(v0) and math.isfinite(v1) and math.isfinite(pr)):
            raise ValueError(f"tool_velocity_to_valve: v_xz must be a finite (2,) array, got {v_xz!r}")
        out = np.empty(3)
        _k.valve_mapping(self._vm, v0, v1, pr, self._ik_active, self.data.qpos, self.data.qvel, out)
        self._ik_flag = True
        return out

    # ------------------------------------------------------------------ stepping
    def step(self, valve_command: np.ndarray) -> SimStep:
        """Advance one control tick with valve commands (3,) for J2–J4 (clipped to [-1, 1]); returns the sample."""
        u = np.asarray(valve_command, dtype=float).reshape(-1)
        if u.shape != (3,):
            raise ValueError(
                f"GrindingSimulator.step: valve_command must have shape (3,), got {np.shape(valve_command)}"
            )
        u0, u1, u2 = u.tolist()
        if not (math.isfinite(u0) and math.isfinite(u1) and math.isfinite(u2)):
            raise ValueError(f"GrindingSimulator.step: valve_command must be finite, got {u!r}")
        if self._last is None:
            raise RuntimeError("GrindingSimulator.step: call reset() first")
        if self._diverged:
            return self._copy_step(self._last)
        self._advance(np.array([min(max(u0, -1.0), 1.0), min(max(u1, -1.0), 1.0), min(max(u2, -1.0), 1.0)]))
        self.t += self.dt
        if self._check_diverged():
            self._diverged = True
            last = self._copy_step(self._last)
            last.diverged = True
            self._last = last
            return self._copy_step(last)
        # the returned sample is fresh and also kept as the last finite state (returned, copied, after a
        # divergence): one allocation per array on the common path; treat samples as read-only
        self._last = step = self._make_step()
        return step

    def _advance(self, u: np.ndarray) -> None:
        """Run ``n_sub`` physics steps with valve command ``u`` (3,) (one compiled call); decimate the sensors."""
        self._ik_active = self._ik_flag
        self._ik_flag = False
        self._valve = u = np.array(u, dtype=np.float64)  # fresh: also the SimStep's ``valve``
        d = self.data
        g = self.grinding
        self._apparent_inverse_mass()
        dec = self.decimator
        args = (self.n_sub, u, self._ss, self._ids, self._hp, self._hs, g._gp, g._gs, g._teeth, g.height, g.strength)
        if self._mj_fn:
            _k.tick(self._mj_fn, self._m_addr, self._d_addr, *args, dec.sos, dec.state, self._xdp, *self._mj_views,
                    self._out)
        else:  # only where the C entry point of mj_step cannot be located (same results, slower)
            m = self.model
            for k in range(self.n_sub):
                _k.substep_pre(k, *args[1:], d.qpos, d.qvel, d.qfrc_applied, d.xfrc_applied, d.site_xpos, d.xipos,
                               self._jac)
                mujoco.mj_step(m, d)
                _k.substep_post(k, self.n_sub, self._ss, self._hs, g._gs, d.sensordata, d.actuator_force, dec.sos,
                                dec.state, self._xdp, self._out)
            _k.finish_tick(self._ss, self._ids, self._hp, self._hs, g._gp, g.height,
                           d.qpos, d.qvel, d.site_xpos, m.dof_frictionloss, self._jac, self._out)
        self._actuators_stale = True  # the packed state moved on; ``actuators`` re-syncs when read

    def _settled_pose(self, cx: float, cz: float) -> np.ndarray:
        """Put the arm at rest with the drum centre at ``(cx, cz)`` [m] and the tool mount at its static deflection
        under the grinder's weight (so a start in a slot does not drop the drum onto the slot floor); returns the
        (6,) arm joint angles."""
        m, d, g = self.model, self.data, self.geometry
        n_arm = 6
        target = np.array([cx, cz])
        aim = target.copy()
        k = m.jnt_stiffness[n_arm:]  # the mount joints' stiffness (none when the mount is rigid)
        q0 = np.zeros(n_arm)
        for _ in range(3):  # the drum-centre offset of the deflected mount, fed back into the arm's IK target
            q2, q3, q4 = planar_inverse(g, float(aim[0]), float(aim[1]), 0.0)
            q0 = np.array([0.0, q2, q3, q4, 0.0, 0.0])
            d.qpos[:] = 0.0
            d.qpos[:n_arm] = q0
            d.qvel[:] = 0.0
            for _ in range(3 if k.size else 0):  # stiffness × deflection = gravity (linear, nearly diagonal)
                mujoco.mj_forward(m, d)
                d.qpos[n_arm:] = -d.qfrc_bias[n_arm:] / k
            mujoco.mj_forward(m, d)
            pos = d.site_xpos[self._drum_sid]
            aim += target - np.array([pos[0], pos[2]])
        return q0

    def _apparent_inverse_mass(self) -> None:
        """The drum centre's apparent inverse mass ``J M⁻¹ Jᵀ`` (x–z block, 1/kg) into the grinding state, for the
        implicit contact damping of :func:`fdn_env.kernels.grinding_step` (updated once per tick)."""
        m, d = self.model, self.data
        jac = self._jac
        mujoco.mj_jacSite(m, d, jac, None, self._drum_sid)
        sol = self._jac_sol
        mujoco.mj_solveM(m, d, sol, jac)
        a = np.matmul(jac, sol.T, out=self._app_scratch)
        gs = self.grinding._gs
        gs[_k.GS_APP_XX] = a[0, 0]
        gs[_k.GS_APP_XZ] = 0.5 * (a[0, 2] + a[2, 0])
        gs[_k.GS_APP_ZZ] = a[2, 2]

    @property
    def _t_phys(self) -> float:
        return float(self._ss[_k.SS_T_PHYS])

    def _update_friction(self) -> None:
        m, qpos, qvel = self.model, self.data.qpos, self.data.qvel
        for j, a in enumerate(self.actuators):
            m.dof_frictionloss[1 + j] = a.seal_friction_torque(float(qpos[1 + j]), float(qvel[1 + j]))

    def _check_diverged(self) -> bool:
        return bool(self._out[_k.OUT_DIVERGED] != 0.0)

    def _make_step(self) -> SimStep:
        d = self.data
        out = self._out
        xpos = d.site_xpos
        qpos = d.qpos
        q, dp, ft = self.sensors.read(qpos[:6], out[_k.OUT_DP:_k.OUT_DP + 6], out[0:6], self.dt)
        return SimStep(
            float(self.t),
            q,
            dp,
            ft,
            d.site_xmat[self._ft_sid].reshape(3, 3).copy(),
            xpos[self._ft_sid].copy(),
            out[_k.OUT_TRUE:_k.OUT_TRUE + 6].copy(),
            bool(out[_k.OUT_CONTACT] != 0.0),
            float(self.grinding.removed_volume - self._removed0),
            float(out[_k.OUT_DEPTH]),
            out[_k.OUT_DRUM:_k.OUT_DRUM + 3].copy(),
            d.qvel[:6].copy(),
            False,
            float(qpos[1] + qpos[2] + qpos[3]),
            self._valve.copy(),
        )

    @staticmethod
    def _copy_step(s: SimStep) -> SimStep:
        return SimStep(
            s.t, s.q.copy(), s.dp.copy(), s.ft_raw.copy(), s.sensor_rotation.copy(), s.sensor_position.copy(),
            s.wrench_true_base.copy(), s.contact, s.removed_volume, s.depth, s.tool_position.copy(), s.qvel.copy(),
            s.diverged, s.tool_pitch, s.valve.copy(),
        )

    # ------------------------------------------------------------------ queries
    def block_height_map(self) -> np.ndarray:
        """(n_x, n_y) block surface heights [m] in the base frame (a copy of the numpy truth)."""
        return self.grinding.height_map()

    def tool_pose_planar(self) -> tuple[float, float, float]:
        """Drum-centre (x, z) [m] and pitch [rad] from the true joint angles (planar kinematics)."""
        q = self.data.qpos
        return planar_forward(self.geometry, float(q[1]), float(q[2]), float(q[3]))

    @property
    def surface_height(self) -> float:
        """Original block surface height in the base frame, m."""
        return self.grinding.top

    def sync_visual_hfield(self) -> int:
        """Copy the height map into the MJCF visual height field; returns its id (re-upload it to the GPU)."""
        m = self.model
        nrow, ncol = int(m.hfield_nrow[self._hfield_id]), int(m.hfield_ncol[self._hfield_id])
        size = m.hfield_size[self._hfield_id]
        g = self.grinding
        xs = m.body_pos[self._block_id, 0] + np.linspace(-size[0], size[0], ncol)
        prof = np.interp(xs, g.column_x(), g.profile())
        base = m.body_pos[self._block_id, 2] + self.geometry.block_top - size[2]
        elev = np.clip((prof - base) / size[2], 0.0, 1.0)
        adr = int(m.hfield_adr[self._hfield_id])
        m.hfield_data[adr: adr + nrow * ncol] = np.tile(elev, nrow)
        return int(self._hfield_id)
