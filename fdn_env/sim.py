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

Sign convention of the true wrench: ``wrench_true_base`` is the cutting wrench as the F/T sensor reports it (the
reaction, ``-F_contact`` and ``-(p_contact - o_sensor) × F_contact``), in the base frame, about the sensor origin —
i.e. what the processed sensor reading (rotated to base, static offset removed) should equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import mujoco
import numpy as np

from fdn_env.arm_model import ArmGeometry, build_model, planar_forward, planar_inverse, planar_jacobian
from fdn_env.grinding import GrindingModel
from fdn_env.hydraulics import HydraulicActuator, supply_pressure
from fdn_env.sensors import Decimator, SensorSuite
from fdn_env.sessions import SessionParams, sample_session

__all__ = ["SimConfig", "SimStep", "GrindingSimulator"]

_N_CH = 18  # decimated channels: ft (6), dp J2-J4 (3), hold torque J1/J5/J6 (3), contact wrench at drum (6)


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings.

    Attributes:
        physics_dt: physics step, s (1 ms).  control_dt: control/sensor period, s (10 ms).
        geometry: arm/block geometry.  preroll_s: settling time run inside ``reset`` before t = 0, s.
        antialias_hz: cut-off of the decimation FIR, Hz.  max_joint_speed: divergence threshold, rad/s.
        ik_damping: damped-least-squares λ of the tool-velocity IK.
        position_gain: joint position-loop gain of the valve mapping, 1/s.  velocity_gain: joint velocity-error
            gain (fraction of the valve's velocity gain).  max_ref_error: anti-windup bound on the reference, rad.
    """

    physics_dt: float = 0.001
    control_dt: float = 0.01
    geometry: ArmGeometry = field(default_factory=ArmGeometry)
    preroll_s: float = 0.5
    antialias_hz: float = 40.0
    max_joint_speed: float = 3.0
    ik_damping: float = 0.02
    position_gain: float = 2.5
    velocity_gain: float = 0.0
    max_ref_error: float = 0.02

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
        self.grinding = GrindingModel(g.block_x0, g.block_x1 - g.block_x0, g.block_top, g.block_half_y)
        self.decimator = Decimator(self.n_sub, _N_CH, cfg.antialias_hz, 1.0 / cfg.physics_dt)
        self.session_params: SessionParams | None = None
        self.actuators: list[HydraulicActuator] = []
        self._last: SimStep | None = None
        self._diverged = False
        self.t = 0.0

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
            gap = 0.8e-3
            cx0 = plan.x_start
            precut = (cx0 + 0.08, cx0 - gap, cz0 - 0.4e-3)
        else:
            cx0 = plan.x_start
            cz0 = top + R + plan.approach_gap
        self.grinding.reset(sp.material, sp.tool, seed=int(s_grind.generate_state(1)[0]), offset_x=ox,
                            offset_z=oz, precut=precut)
        q2, q3, q4 = planar_inverse(g, cx0, cz0, 0.0)
        q0 = np.array([0.0, q2, q3, q4, 0.0, 0.0])
        d.qpos[:] = q0
        d.qvel[:] = 0.0
        d.ctrl[:] = [q0[0], q0[4], q0[5]]
        mujoco.mj_forward(m, d)
        init_rng = np.random.default_rng(s_init)
        bias = d.qfrc_bias.copy()
        for j, a in enumerate(self.actuators):
            p_b = float(init_rng.uniform(0.2, 0.35)) * sp.supply.pressure
            a.set_equilibrium(float(q0[1 + j]), float(bias[1 + j]), p_b)
        self.sensors = SensorSuite(sp.sensors, np.random.default_rng(s_sens))
        # valve mapping state (operator "feel" of the valve gain and dead band)
        self._qref = q0[1:4].copy()
        self._ik_active = False
        self._ik_flag = False
        self._valve_gain = np.array([self._joint_speed_per_command(j) for j in range(3)])
        self._valve_gain *= init_rng.uniform(0.85, 1.15, 3)
        self._db_comp = np.array([a.deadband for a in self.actuators]) * init_rng.uniform(0.75, 1.0, 3)
        self._valve = np.zeros(3)
        self._diverged = False
        self._t_phys = 0.0
        self._update_friction()
        # settle (not recorded)
        self.decimator.buf[:] = 0.0
        n_pre = int(round(self.config.preroll_s / self.dt))
        for _ in range(n_pre):
            self._advance(self.tool_velocity_to_valve(np.zeros(2)))
        self._removed0 = self.grinding.removed_volume  # pre-cut slot volume is not counted
        self.t = 0.0
        self._last = self._make_step()
        return self._copy_step(self._last)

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
        reference to the current pose. The tool velocity the valves can realise is about 1 cm/s.

        Args:
            v_xz: (2,) drum-centre velocity in base x and z, m/s.
            pitch_rate: tool pitch rate, rad/s.

        Returns:
            (3,) valve commands for J2, J3, J4 (fresh array).
        """
        v = np.asarray(v_xz, dtype=float).reshape(-1)
        if v.shape != (2,) or not np.all(np.isfinite(v)) or not math.isfinite(float(pitch_rate)):
            raise ValueError(f"tool_velocity_to_valve: v_xz must be a finite (2,) array, got {v_xz!r}")
        cfg = self.config
        qpos = self.data.qpos
        qvel = self.data.qvel
        q = np.array([qpos[1], qpos[2], qpos[3]])
        qd = np.array([qvel[1], qvel[2], qvel[3]])
        if not self._ik_active:
            self._qref = q.copy()
        jac = planar_jacobian(self.geometry, q[0], q[1], q[2])
        target = np.array([v[0], v[1], float(pitch_rate)])
        lam2 = cfg.ik_damping**2
        qd_des = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(3), target)
        # keep the direction when a joint would exceed its achievable speed (uniform scaling, not clipping)
        limit = 0.8 * np.abs(self._valve_gain) * (1.0 - self._db_comp)
        over = float(np.max(np.abs(qd_des) / limit))
        if over > 1.0:
            qd_des = qd_des / over
        self._qref = self._qref + qd_des * self.dt
        err = np.clip(self._qref - q, -cfg.max_ref_error, cfg.max_ref_error)
        self._qref = q + err
        gain = self._valve_gain
        u = qd_des / gain + cfg.position_gain * err / gain + cfg.velocity_gain * (qd_des - qd) / gain
        db = self._db_comp
        u = np.where(np.abs(u) > 1e-4, np.sign(u) * db + u * (1.0 - db), 0.0)
        self._ik_flag = True
        return np.clip(u, -1.0, 1.0)

    # ------------------------------------------------------------------ stepping
    def step(self, valve_command: np.ndarray) -> SimStep:
        """Advance one control tick with valve commands (3,) for J2–J4 (clipped to [-1, 1]); returns the sample."""
        u = np.asarray(valve_command, dtype=float).reshape(-1)
        if u.shape != (3,):
            raise ValueError(
                f"GrindingSimulator.step: valve_command must have shape (3,), got {np.shape(valve_command)}"
            )
        if not np.all(np.isfinite(u)):
            raise ValueError(f"GrindingSimulator.step: valve_command must be finite, got {u!r}")
        if self._last is None:
            raise RuntimeError("GrindingSimulator.step: call reset() first")
        if self._diverged:
            return self._copy_step(self._last)
        self._advance(np.clip(u, -1.0, 1.0))
        self.t += self.dt
        if self._check_diverged():
            self._diverged = True
            last = self._copy_step(self._last)
            last.diverged = True
            self._last = last
            return self._copy_step(last)
        self._last = self._make_step()
        return self._copy_step(self._last)

    def _advance(self, u: np.ndarray) -> None:
        """Run ``n_sub`` physics steps with valve command ``u`` (3,); fill the decimator."""
        self._ik_active = getattr(self, "_ik_flag", False)
        self._ik_flag = False
        self._valve = u.copy()
        m, d = self.model, self.data
        h = self.config.physics_dt
        u2, u3, u4 = float(u[0]), float(u[1]), float(u[2])
        a2, a3, a4 = self.actuators
        grind = self.grinding
        qpos, qvel = d.qpos, d.qvel
        qfrc = d.qfrc_applied
        xfrc = d.xfrc_applied[self._gid]
        drum_pos = d.site_xpos[self._drum_sid]
        com = d.xipos[self._gid]
        sens = d.sensordata
        act_force = d.actuator_force
        buf = self.decimator.buf
        k0 = self.n_sub
        sup = self.supply
        ripple = sup.ripple != 0.0
        ps = sup.pressure
        mj_step = mujoco.mj_step
        t_phys = self._t_phys
        for k in range(self.n_sub):
            if ripple:
                ps = supply_pressure(sup, t_phys)
            qp = qpos.tolist()
            qv = qvel.tolist()
            t2 = a2.step(u2, qp[1], qv[1], ps, h)
            t3 = a3.step(u3, qp[2], qv[2], ps, h)
            t4 = a4.step(u4, qp[3], qv[3], ps, h)
            qfrc[1:4] = (t2, t3, t4)
            c = drum_pos.tolist()
            ip = com.tolist()
            fx, fy, fz, mx, my, mz = grind.step(c[0], c[1], c[2], h)
            rx = c[0] - ip[0]
            ry = c[1] - ip[1]
            rz = c[2] - ip[2]
            xfrc[:] = (fx, fy, fz, mx + ry * fz - rz * fy, my + rz * fx - rx * fz, mz + rx * fy - ry * fx)
            mj_step(m, d)
            t_phys += h
            row = buf[k0 + k]
            row[0:6] = sens
            row[6:9] = (a2.pressure_a - a2.pressure_b, a3.pressure_a - a3.pressure_b, a4.pressure_a - a4.pressure_b)
            row[9:12] = act_force
            row[12:18] = (fx, fy, fz, mx, my, mz)
        self._t_phys = t_phys
        self._filtered = self.decimator.output()
        self._update_friction()

    def _update_friction(self) -> None:
        m, qpos, qvel = self.model, self.data.qpos, self.data.qvel
        for j, a in enumerate(self.actuators):
            m.dof_frictionloss[1 + j] = a.seal_friction_torque(float(qpos[1 + j]), float(qvel[1 + j]))

    def _check_diverged(self) -> bool:
        d = self.data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            return True
        if float(np.max(np.abs(d.qvel))) > self.config.max_joint_speed:
            return True
        for a in self.actuators:
            if not (math.isfinite(a.pressure_a) and math.isfinite(a.pressure_b)):
                return True
        return not np.all(np.isfinite(self._filtered))

    def _make_step(self) -> SimStep:
        d = self.data
        y = self._filtered
        rot = d.site_xmat[self._ft_sid].reshape(3, 3).copy()
        origin = d.site_xpos[self._ft_sid].copy()
        centre = d.site_xpos[self._drum_sid].copy()
        force = y[12:15]
        moment = y[15:18] + np.cross(centre - origin, force)
        true_base = -np.concatenate([force, moment])
        hold = y[9:12] / self.session_params.sensors.hold_displacement
        dp_true = np.array([hold[0], y[6], y[7], y[8], hold[1], hold[2]])
        qpos = d.qpos.copy()
        sens = self.sensors
        cx, cz = float(centre[0]), float(centre[2])
        g = self.grinding
        contact = bool(g.surface_clearance(cx, cz) < 0.1e-3)
        return SimStep(
            t=float(self.t),
            q=sens.encoders(qpos),
            dp=sens.pressures(dp_true),
            ft_raw=sens.force_torque(y[0:6], self.dt),
            sensor_rotation=rot,
            sensor_position=origin,
            wrench_true_base=true_base,
            contact=contact,
            removed_volume=float(g.removed_volume - self._removed0),
            depth=float(g.depth_below_surface(cx, cz)),
            tool_position=centre,
            qvel=d.qvel.copy(),
            diverged=False,
            tool_pitch=float(qpos[1] + qpos[2] + qpos[3]),
            valve=self._valve.copy(),
        )

    @staticmethod
    def _copy_step(s: SimStep) -> SimStep:
        return replace(
            s,
            q=s.q.copy(), dp=s.dp.copy(), ft_raw=s.ft_raw.copy(), sensor_rotation=s.sensor_rotation.copy(),
            sensor_position=s.sensor_position.copy(), wrench_true_base=s.wrench_true_base.copy(),
            tool_position=s.tool_position.copy(), qvel=s.qvel.copy(), valve=s.valve.copy(),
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
        prof = np.interp(xs, g.column_x(), np.asarray(g.height))
        base = m.body_pos[self._block_id, 2] + self.geometry.block_top - size[2]
        elev = np.clip((prof - base) / size[2], 0.0, 1.0)
        adr = int(m.hfield_adr[self._hfield_id])
        m.hfield_data[adr: adr + nrow * ncol] = np.tile(elev, nrow)
        return int(self._hfield_id)
