"""Model-based wrench observer: what a hydraulics engineer tries first (Δp → joint torque − rigid-body model → wrench).

Per 100 Hz sample and stream, from what a real controller has — the nominal arm model, the encoder readings ``q``
and the Δp transducers ``u`` (no valve command, no chamber pressures, no simulator state):

1. **Filtering.** ``q`` and ``Δp`` go through the project's causal input filter
   (:class:`estimator.signal.CausalInputFilter`: 4th-order Butterworth at ``cutoff_hz``, then causal
   Savitzky-Golay derivatives) → ``q_f``, ``q̇``, ``q̈``, ``Δp_f``. Both sides of the torque balance therefore carry
   the same Butterworth lag.
2. **Actuator torque** of J2–J4 through the nominal torque model of :mod:`fdn_env.hydraulics`
   (``default_actuator_params()``): rotary ``τ = s D_r Δp``; cylinder ``τ = r(q) (A_A p_A − A_B p_B)
   = r(q) (A_A Δp + A_rod p_B)`` with ``A_rod = A_A − A_B``. **Δp alone does not give the force of an asymmetric
   cylinder**: the chamber pressure level ``p_B`` is not measured. Assumption (``pressure_model``):

   * ``"flow_balance"`` (default): ``p̂_B`` starts at ``return_pressure`` and, while the rod moves
     (``|ṙ| > rod_speed_threshold``), relaxes with time constant ``pressure_tau_s`` toward the steady orifice flow
     balance of a symmetric closed-centre valve at the nominal supply ``p_S`` and tank ``p_T`` pressures
     (extending: ``(p_S − p_A) = α² (p_B − p_T)``, retracting: ``(p_A − p_T) = α² (p_S − p_B)``, ``α = A_A/A_B``);
     at rest the chambers are locked and ``p̂_B`` is held;
   * ``"constant"``: ``p̂_B = return_pressure`` throughout;
   * ``"load"``: the input is the load pressure ``p_A − (A_B/A_A) p_B`` of two chamber transducers
     (``SimConfig.actuation_signal="load"``), so ``τ = r A_A u`` with no level to guess.

   The static tare (step 4) removes ``A_rod r (p_B(0) − p̂_B(0))``. The error left is
   ``r A_rod (p_B − p̂_B)``: measured on a 40 s soft operator episode ≈ 0.4 MPa rms on J2 and ≈ 1.4 MPa on J3 for
   ``flow_balance`` (7 MPa on J3 for a constant level) — i.e. tens of Nm, of the order of the cutting torques; in
   closed loop on ForceGrinding-v0 the flow balance gives ≈ 100 N rms error on fz, a constant level ≈ 550 N. It is
   the dominant error of this observer, with seal (Coulomb) friction, the rigid tool mount of its model and the
   mass/supply scatter the simulator draws per episode.
3. **Rigid-body model.** ``mujoco.mj_inverse`` on the observer's own copy of the arm
   (:func:`fdn_env.arm_model.build_model` with a rigid tool mount, nominal masses, J2–J4 viscous damping = the
   nominal ``viscous`` coefficients, friction loss off) at ``(q_f, q̇, q̈)`` gives gravity + Coriolis + inertia +
   viscous torque; the nominal Coulomb seal friction (``seal_friction_torque`` at the estimated pressures,
   smoothed sign of ``q̇``) is added when ``coulomb`` is on. The Δp transducers sit at the joints (a 200–500 Hz
   first-order transducer, no hydraulic line in the measurement), so the model torque needs no time alignment.
4. **Tare.** The external joint torque ``τ_ext = τ_model − τ_act`` (from ``M q̈ + c + D q̇ + F_c = τ_act + τ_ext``)
   is averaged over the first ``static_s`` seconds of each stream (no contact, arm at rest) and that offset is
   subtracted afterwards (Δp transducer offsets, the unknown initial pressure level, mass errors at the start pose).
   Before then the stream is not ``warm``.
5. **Wrench.** ``τ_ext = Jᵀ w_tool`` with the 6×3 Jacobian (``mj_jacSite`` at the F/T site, base frame) of the
   pitch joints J2–J4; they span only the planar components **fx, fz, my** (about the sensor origin), so
   ``(fx, fz, my)`` is solved from the 3×3 system and the sign flipped to the sensor convention (the reaction the
   F/T sensor reports, as ``info["wrench"]``). fy, mx, mz are unobservable from J2–J4: their mean is 0 and their
   std the prior of :data:`DEFAULT_STD`. An optional output low-pass (``output_hz``) trades noise for lag.

Lag and noise come out as they are (see the benchmark and the README table): a step of a consistent Δp reaches
50 % of the wrench after 30 ms and 90 % after 40 ms (13 % overshoot, the 15 Hz Butterworth); the transducers'
hydraulic lines (4–10 Hz in the simulator) add their own 20–40 ms; the std reported per component is the
configured ``std`` (an rms error level calibrated on simulated episodes, see :data:`DEFAULT_STD`), multiplied by
``invalid_std_factor`` while the input is invalid.

Exposed as a wrench source of the protocol (``estimator.sources``): ``make_source("observer")``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import mujoco
import numpy as np
import scipy.signal

from estimator.signal import CausalInputFilter
from fdn_env.arm_model import HYDRAULIC_JOINTS, ArmGeometry, build_model
from fdn_env.hydraulics import P_TANK, HydraulicActuator, SupplyParams, default_actuator_params
from policies._protocol import WrenchEstimate, stream_mask

__all__ = ["ObserverConfig", "WrenchObserver", "ObserverSource", "OBSERVED_COMPONENTS", "DEFAULT_STD", "LOAD_STD"]

#: wrench components (indices into fx, fy, fz, mx, my, mz) that J2–J4 observe
OBSERVED_COMPONENTS = (0, 2, 4)
#: default per-component std of the observer, N / Nm (fx, fy, fz, mx, my, mz): for fx, fz, my the rms error against
#: the true wrench measured in closed loop on ForceGrinding-v0 (impedance controller on the true sensor, seeds 0-2 of
#: both sessions: ≈ 265 N, 100 N, 80 Nm; ``benchmarks/bench_controller.py`` prints the current figures), for the
#: unobservable fy, mx, mz the prior ``estimator.sources.PRIOR_STD``
DEFAULT_STD = (270.0, 150.0, 110.0, 50.0, 85.0, 50.0)
#: the same for ``pressure_model="load"`` on an env that records the load pressure (``python
#: benchmarks/bench_controller.py --parts observer --episodes 3 --actuation-signal load``: fx/fz/my ≈ 100, 42, 60 with
#: biases of a few N — the chamber-pressure level was the Δp observer's dominant error)
LOAD_STD = (100.0, 150.0, 45.0, 50.0, 60.0, 50.0)


@dataclass(frozen=True)
class ObserverConfig:
    """Settings of :class:`WrenchObserver` (SI units).

    Attributes:
        fs_hz: sample rate, Hz.
        cutoff_hz: Butterworth cut-off of the causal input filter for q and Δp, Hz.
        savgol_window, savgol_polyorder: causal Savitzky-Golay differentiator of q.
        pressure_model: ``"flow_balance"`` or ``"constant"`` chamber-pressure-level assumption for a Δp input, or
            ``"load"`` for a load-pressure input (module docstring).
        return_pressure: assumed rod-side pressure p_B at rest / at the start, Pa.
        supply_pressure: nominal supply pressure p_S, Pa (None: ``SupplyParams().pressure``).
        pressure_tau_s: relaxation time of p̂_B toward the flow balance while moving, s.
        rod_speed_threshold: rod speed below which the chambers count as locked, m/s.
        coulomb: add the nominal Coulomb seal friction to the model torque.
        output_hz: optional 2nd-order Butterworth low-pass of the wrench estimate, Hz (0 disables).
        static_s: tare window at the start of each stream, s.
        std: (6,) reported std per component, N / Nm (None: :data:`DEFAULT_STD`, or :data:`LOAD_STD` for
            ``pressure_model="load"``; resolved at construction, so ``dataclasses.replace`` of the pressure model
            keeps the old level unless it is given ``std=None`` too).
        invalid_std_factor: std multiplier while the input is invalid (held).
        horizons_s: forecast horizons of the source protocol, s (the estimate is held constant over them).
    """

    fs_hz: float = 100.0
    cutoff_hz: float = 15.0
    savgol_window: int = 31
    savgol_polyorder: int = 3
    pressure_model: str = "flow_balance"
    return_pressure: float = 5.0e6
    supply_pressure: float | None = None
    pressure_tau_s: float = 3.0
    rod_speed_threshold: float = 2.0e-5
    coulomb: bool = True
    output_hz: float = 0.0
    static_s: float = 1.0
    std: tuple[float, ...] | None = None
    invalid_std_factor: float = 3.0
    horizons_s: tuple[float, ...] = (0.1,)

    def __post_init__(self) -> None:
        if self.pressure_model not in ("flow_balance", "constant", "load"):
            raise ValueError(f"ObserverConfig.pressure_model must be 'flow_balance', 'constant' or 'load', "
                             f"got {self.pressure_model!r}")
        for name in ("fs_hz", "cutoff_hz", "pressure_tau_s", "static_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"ObserverConfig.{name} must be a finite number > 0, got {v!r}")
        for name in ("output_hz", "return_pressure", "rod_speed_threshold"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"ObserverConfig.{name} must be a finite number >= 0, got {v!r}")
        if self.std is None:  # the calibrated level of this input signal
            object.__setattr__(self, "std", LOAD_STD if self.pressure_model == "load" else DEFAULT_STD)
        std = np.asarray(self.std, dtype=float)
        if std.shape != (6,) or not np.all(np.isfinite(std)) or np.any(std <= 0):
            raise ValueError(f"ObserverConfig.std must be 6 finite values > 0, got {self.std!r}")
        if not self.invalid_std_factor >= 1.0:
            raise ValueError(f"ObserverConfig.invalid_std_factor must be >= 1, got {self.invalid_std_factor!r}")
        if len(self.horizons_s) < 1 or not all(h >= 0 and math.isfinite(h) for h in self.horizons_s):
            raise ValueError(f"ObserverConfig.horizons_s must be >= 1 finite values >= 0, got {self.horizons_s!r}")

    def as_dict(self) -> dict:
        """JSON-serialisable settings."""
        d = asdict(self)
        d["std"] = list(self.std)
        d["horizons_s"] = list(self.horizons_s)
        return d


class WrenchObserver:
    """Batched model-based wrench observer over ``n_streams`` streams (see the module docstring).

    Args:
        n_streams: number of independent streams S.
        config: :class:`ObserverConfig` (or a dict of its fields).
        geometry: arm geometry of the nominal model (default: :class:`fdn_env.arm_model.ArmGeometry`).
        actuator_params: nominal J2, J3, J4 actuator parameters (default: ``default_actuator_params()``).
    """

    def __init__(self, n_streams: int = 1, config: ObserverConfig | dict | None = None,
                 geometry: ArmGeometry | None = None, actuator_params: tuple | None = None):
        if int(n_streams) != n_streams or n_streams < 1:
            raise ValueError(f"WrenchObserver: n_streams must be a positive integer, got {n_streams!r}")
        self.config = cfg = config if isinstance(config, ObserverConfig) else ObserverConfig(**(config or {}))
        self.n_streams = s = int(n_streams)
        # the observer's rigid-body model: the elastomer tool mount is rigid (its ~10 Hz dynamics lie in the band
        # the estimator, not this quasi-static observer, is for)
        self.model = build_model(replace(geometry or ArmGeometry(), mount_hz=0.0))
        m = self.model
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.data = mujoco.MjData(m)
        self.actuators = [HydraulicActuator(p) for p in (actuator_params or default_actuator_params())]
        m.dof_frictionloss[:] = 0.0
        m.dof_damping[:] = 0.0
        self._dofs = np.array([m.jnt_dofadr[j] for j in HYDRAULIC_JOINTS])
        for a, dof in zip(self.actuators, self._dofs, strict=True):
            m.dof_damping[dof] = a.p.viscous
        self._ft_site = m.site("ft").id
        self.n_joints = m.nq
        self.supply = float(SupplyParams().pressure if cfg.supply_pressure is None else cfg.supply_pressure)
        self.filter = CausalInputFilter(s, self.n_joints, cfg.fs_hz, cutoff_hz=cfg.cutoff_hz,
                                        savgol_window=cfg.savgol_window, savgol_polyorder=cfg.savgol_polyorder)
        self.dt = 1.0 / cfg.fs_hz
        self._out_sos = (scipy.signal.butter(2, cfg.output_hz, fs=cfg.fs_hz, output="sos")
                         if cfg.output_hz > 0 else None)
        self._out_zi = None if self._out_sos is None else np.zeros((self._out_sos.shape[0], s, 2, 3))
        self._out_fresh = np.ones(s, dtype=bool)
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._n_static = max(int(round(cfg.static_s * cfg.fs_hz)), 1)
        self._pb = np.full((s, 3), cfg.return_pressure)
        self._tare_sum = np.zeros((s, 3))
        self._tare = np.zeros((s, 3))
        self._count = np.zeros(s, dtype=np.int64)
        self._last = np.zeros((s, 3))
        self._last_q = np.zeros((s, self.n_joints))
        self._last_u = np.zeros((s, self.n_joints))
        self._started = np.zeros(s, dtype=bool)
        self.last_joint_torque = np.zeros((s, 3))  # τ_ext of J2–J4 after the tare, Nm (diagnostics)

    # ------------------------------------------------------------------------------------------------
    @property
    def warm(self) -> np.ndarray:
        """(S,) the tare window is complete."""
        return self._count >= self._n_static

    def reset(self, stream_ids: Any = None) -> None:
        """Forget the selected streams (None = all; indices or (S,) bool mask): new tare, new filter state."""
        mask = stream_mask(stream_ids, self.n_streams)
        self.filter.reset(mask)
        if self._out_zi is not None:
            self._out_zi[:, mask] = 0.0
        self._out_fresh[mask] = True
        self._pb[mask] = self.config.return_pressure
        self._tare_sum[mask] = 0.0
        self._tare[mask] = 0.0
        self._count[mask] = 0
        self._last[mask] = 0.0
        self._started[mask] = False

    # ------------------------------------------------------------------------------------------------
    def _actuator_torque(self, q: np.ndarray, qd: np.ndarray, dp: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
        """Actuator and Coulomb torques (3,) of stream ``s`` at filtered (q, q̇, Δp) of J2–J4; updates p̂_B."""
        cfg = self.config
        tau = np.empty(3)
        coul = np.zeros(3)
        k = self.dt / cfg.pressure_tau_s
        for j, a in enumerate(self.actuators):
            qj, qdj, dpj = float(q[j]), float(qd[j]), float(dp[j])
            r = a.moment_arm(qj)
            if a.kind == "rotary":
                tau[j] = r * dpj
                pa = self._pb[s, j] + dpj
            elif cfg.pressure_model == "load":  # u is the load pressure F / A_A (two chamber transducers)
                tau[j] = r * a.area_a * dpj
                pb = self._pb[s, j]
                pa = dpj + (a.area_b / a.area_a) * pb
                dpj = pa - pb
            else:
                pb = self._pb[s, j]
                if cfg.pressure_model == "flow_balance":
                    v = r * qdj
                    al2 = (a.area_a / a.area_b) ** 2
                    if v > cfg.rod_speed_threshold:
                        pb += k * ((self.supply - dpj + al2 * P_TANK) / (1.0 + al2) - pb)
                    elif v < -cfg.rod_speed_threshold:
                        pb += k * ((P_TANK + al2 * self.supply - dpj) / (1.0 + al2) - pb)
                    pb = min(max(pb, P_TANK), self.supply)
                    self._pb[s, j] = pb
                tau[j] = r * (a.area_a * dpj + (a.area_a - a.area_b) * pb)
                pa = pb + dpj
            if cfg.coulomb:
                a.pressure_a, a.pressure_b = max(pa, 0.0), max(pa - dpj, 0.0)
                level = a.seal_friction_torque(qj, qdj)
                speed_eps = a.p.stribeck_velocity / (abs(r) if a.kind == "cylinder" else 1.0)
                coul[j] = level * math.tanh(qdj / max(speed_eps, 1e-9))
        return tau, coul

    def _model_torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Inverse-dynamics torque (nv,) at (q, q̇, q̈): gravity + Coriolis + inertia + viscous."""
        d = self.data
        d.qpos[:] = q
        d.qvel[:] = qd
        d.qacc[:] = qdd
        mujoco.mj_inverse(self.model, d)
        return d.qfrc_inverse.copy()

    def _tool_wrench(self, q: np.ndarray, tau_ext: np.ndarray) -> np.ndarray:
        """(fx, fz, my) in the sensor convention from the external torques (3,) of J2–J4 at pose q (Jacobian)."""
        d = self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        mujoco.mj_jacSite(self.model, d, self._jacp, self._jacr, self._ft_site)
        cols = self._dofs
        a = np.stack([self._jacp[0, cols], self._jacp[2, cols], self._jacr[1, cols]], axis=1)  # (3 joints, 3 comps)
        # τ_ext = Jᵀ w_tool; the sensor reports the reaction, w_sensor = −w_tool
        return -np.linalg.solve(a, tau_ext)

    def update(self, q: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Consume one sample per stream.

        Args:
            q: (S, 6) joint positions, rad; u: (S, 6) Δp readings, Pa (J2–J4 used). Rows with NaN/Inf are missing.

        Returns:
            ``(wrench (S, 6), valid (S,), warm (S,))``: the wrench estimate in the sensor convention (base frame,
            N / Nm, about the sensor origin; zeros outside fx, fz, my), the sample was usable, the tare is done.
            Missing samples hold the last estimate.
        """
        s, n = self.n_streams, self.n_joints
        q = np.asarray(q, dtype=np.float64).reshape(s, n)
        u = np.asarray(u, dtype=np.float64).reshape(s, n)
        valid = np.isfinite(q).all(axis=1) & np.isfinite(u).all(axis=1)
        self._last_q[valid] = q[valid]
        self._last_u[valid] = u[valid]
        if not valid.any():
            return self._wrench6(self._last), valid, self.warm
        q_in = np.where(valid[:, None], q, self._last_q)
        u_in = np.where(valid[:, None], u, self._last_u)
        first = valid & ~self._started
        if first.any():  # filter u relative to the first sample (zero-state Butterworth starts without a step)
            self.filter.set_u_offset(u[first], first)
        feats = self.filter.update(q_in, u_in)  # (S, 5n): [Δq_f, q̇, q̈, u_f − u_0, q0]
        qf = feats[:, :n] + feats[:, 4 * n:]
        qd, qdd = feats[:, n:2 * n], feats[:, 2 * n:3 * n]
        uf = feats[:, 3 * n:4 * n] + self.filter.u_offset
        j = np.asarray(HYDRAULIC_JOINTS)
        tau_model = np.empty((s, 3))
        tau_act = np.empty((s, 3))
        for i in range(s):
            tm = self._model_torque(qf[i], qd[i], qdd[i])[self._dofs]
            ta, coul = self._actuator_torque(qf[i, j], qd[i, j], uf[i, j], i)
            tau_model[i] = tm + coul
            tau_act[i] = ta
        tau_ext = tau_model - tau_act  # = Jᵀ w_tool (the joint torque the contact applies)
        upd = valid
        self._started |= valid
        in_tare = upd & (self._count < self._n_static)
        self._tare_sum[in_tare] += tau_ext[in_tare]
        self._count[upd] += 1
        done = in_tare & (self._count == self._n_static)
        self._tare[done] = self._tare_sum[done] / self._n_static
        tau_ext = tau_ext - self._tare
        self.last_joint_torque = tau_ext
        w = np.empty((s, 3))
        for i in range(s):
            w[i] = self._tool_wrench(qf[i], tau_ext[i])
        w = np.where(self.warm[:, None], w, 0.0)
        if self._out_sos is not None:
            fresh = self._out_fresh & self.warm
            if fresh.any():
                zi0 = scipy.signal.sosfilt_zi(self._out_sos)  # (n_sections, 2) steady state for a unit step
                self._out_zi[:, fresh] = zi0[:, None, :, None] * w[fresh][None, :, None, :]
                self._out_fresh[fresh] = False
            y, self._out_zi = scipy.signal.sosfilt(self._out_sos, w[None], axis=0, zi=self._out_zi)
            w = y[0]
        self._last = np.where(valid[:, None], w, self._last)
        return self._wrench6(self._last), valid, self.warm

    @staticmethod
    def _wrench6(w3: np.ndarray) -> np.ndarray:
        out = np.zeros((w3.shape[0], 6))
        out[:, OBSERVED_COMPONENTS] = w3
        return out


@dataclass
class ObserverSource:
    """The observer as a wrench source of the protocol (``estimator.sources``): ``make_source("observer")``.

    ``update(q, u, measurement=None)`` ignores ``measurement``. mean (S, H, 6) is the observer estimate held over
    the horizons (no prediction), std (S, H, 6) the configured per-component std (× ``invalid_std_factor`` on
    invalid input); ``valid`` = input finite and the tare done; never NaN.

    Args:
        n_streams: number of streams S.  config: :class:`ObserverConfig` or a dict of its fields.
        horizons_s: overrides ``config.horizons_s``.  static_s: overrides ``config.static_s``.
    """

    n_streams: int = 1
    config: ObserverConfig | dict | None = None
    horizons_s: tuple[float, ...] | None = None
    static_s: float | None = None
    observer: WrenchObserver = field(init=False, repr=False)

    def __post_init__(self) -> None:
        cfg = self.config if isinstance(self.config, ObserverConfig) else ObserverConfig(**(self.config or {}))
        changes = {}
        if self.horizons_s is not None:
            changes["horizons_s"] = tuple(float(h) for h in np.atleast_1d(self.horizons_s))
        if self.static_s is not None:
            changes["static_s"] = float(self.static_s)
        if changes:
            cfg = ObserverConfig(**{**asdict(cfg), **changes})
        self.config = cfg
        self.horizons_s = tuple(cfg.horizons_s)
        self.observer = WrenchObserver(self.n_streams, cfg)
        self._std = np.asarray(cfg.std, dtype=np.float64)

    @property
    def u_kind(self) -> str:
        """The pressure signal this observer models (``fdn_env.sim.U_KINDS``): the load pressure with
        ``pressure_model="load"``, Δp otherwise (checked against the env by ``fdn_env.wrappers.check_u_kind``)."""
        from fdn_env.sim import U_KINDS

        return U_KINDS["load" if self.config.pressure_model == "load" else "differential"]

    def reset(self, stream_ids: Any = None, **kwargs: Any) -> None:
        """Forget the selected streams (None = all; indices or (S,) bool mask)."""
        self.observer.reset(stream_ids)

    def update(self, q: np.ndarray, u: np.ndarray, measurement: np.ndarray | None = None) -> WrenchEstimate:
        """One sample per stream (q (S, n) rad, u (S, n) Pa) → :class:`WrenchEstimate` (S, H, 6)."""
        h = len(self.horizons_s)
        try:
            w, valid, warm = self.observer.update(q, u)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            w = self.observer._wrench6(self.observer._last)
            valid = np.zeros(self.n_streams, dtype=bool)
            warm = self.observer.warm
        ok = valid & warm
        std = np.where(ok[:, None], self._std, self._std * self.config.invalid_std_factor)
        w = np.where(np.isfinite(w), w, 0.0)
        mean = np.repeat(w[:, None, :], h, axis=1)
        return WrenchEstimate(mean, np.repeat(std[:, None, :], h, axis=1), ok, warm.copy())
