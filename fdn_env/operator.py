"""Scripted teleoperator: a human-like joystick operator that excavates one episode along its plan.

Per 100 Hz tick :meth:`ScriptedOperator.command` maps the observed state (drum position, tool pitch, contact force
— what a human sees and feels) to a drum-centre velocity command ``v_xz`` [m/s] and a pitch rate [rad/s]; the
simulator's ``tool_velocity_to_valve`` turns it into valve commands.

Phases (``PHASES``): ``static`` (no motion, for the F/T offset), ``approach`` (to just above the surface at the
cut start; start "above" only), ``plunge`` (−z to the target depth ``d_z``), ``traverse`` (−x by ``d_x`` at the
session feed while holding depth), ``retract`` (+z out of the cut), ``hold`` (static until the end).

Human-like variability: piecewise-constant joystick segments (0.3–3 s, log-normal speed gain, smoothed ramps),
pauses (Poisson), a slow depth-perception wobble, pitch wobble, and a force reflex (back off and slow down when the
contact force exceeds the limit).

Force-paced plunge (``plan.plunge_force`` set): a vertical plunge cuts the whole engaged chord of the drum at once,
so at a traverse-like speed it loads the drum several times harder than the traverse. Drum-cutter operators sump in
slowly and feel their way down: the plunge speed is scaled by an override ``s`` in [0.05, 1] that integrates the
relative force error, ``ds/dt = (1 − F/F*) / plunge_adapt_s`` (F: the felt, 0.25 s low-passed contact force; F*:
``plunge_force``), so the plunge runs at ``plunge_rate`` while the load is below F* and slows until it holds F*.
"""

from __future__ import annotations

import math

import numpy as np

from fdn_env.sessions import SessionParams

__all__ = ["PHASES", "ScriptedOperator"]

PHASES = ("static", "approach", "plunge", "traverse", "retract", "hold", "done")


def _clip(x: float, limit: float) -> float:
    """``x`` clipped to [-limit, limit] (as ``np.clip``, on a Python float)."""
    return min(max(x, -limit), limit)


class ScriptedOperator:
    """Joystick operator for one episode.

    Args:
        params: the episode's session parameters (its ``plan`` drives the phases).
        rng: random generator (jitter, pauses, wobble).
        surface_z: original block surface height in the base frame, m.
        drum_radius: drum radius, m.
    """

    def __init__(self, params: SessionParams, rng: np.random.Generator, surface_z: float, drum_radius: float):
        self.params = params
        self.plan = params.plan
        self.rng = rng
        self.surface_z = float(surface_z)
        self.radius = float(drum_radius)
        self.dt = 0.01
        self.phase = "static"
        self.phase_t0 = 0.0
        self.t = 0.0
        self._seg_left = 0.0
        self._seg_gain = 1.0
        self._gain = 1.0
        self._pause_left = 0.0
        self._reflex_left = 0.0
        self._slow_left = 0.0
        self._force_lp = 0.0
        self._plunge_s = 1.0
        self._wobble = 0.0
        self._pitch_wobble = 0.0
        self._v_cmd = np.zeros(2)
        self.x_cut_start: float | None = None
        self.traverse_end_x: float | None = None
        self.phase_log: list[tuple[str, float]] = [("static", 0.0)]

    @property
    def done(self) -> bool:
        """True once the plan (and the optional ``seconds`` limit) is complete."""
        return self.phase == "done"

    def _enter(self, phase: str) -> None:
        self.phase = phase
        self.phase_t0 = self.t
        self.phase_log.append((phase, round(self.t, 2)))

    def _segment(self) -> float:
        """Current joystick speed gain (piecewise constant, smoothed)."""
        p = self.plan
        if self._seg_left <= 0.0:
            s = math.sqrt(math.log(1.0 + p.jitter_cov**2))
            self._seg_gain = float(self.rng.lognormal(-0.5 * s * s, s))
            self._seg_left = float(self.rng.uniform(*p.segment_s))
        self._seg_left -= self.dt
        self._gain += (self._seg_gain - self._gain) * (self.dt / 0.3)
        return self._gain

    def command(self, obs) -> tuple[np.ndarray, float]:
        """Velocity command for the tick following the observation ``obs`` (a ``SimStep``).

        Returns:
            ``(v_xz, pitch_rate)``: drum-centre velocity (2,) [m/s] in x and z, tool pitch rate [rad/s].
        """
        p = self.plan
        self.t = float(obs.t)
        x, _, z = obs.tool_position.tolist()
        f3 = obs.wrench_true_base[:3]
        force = math.sqrt(float(f3.dot(f3)))  # = np.linalg.norm (the same dot product), without its overhead
        self._force_lp += (force - self._force_lp) * (self.dt / 0.25)
        # slow perception wobble of the depth (OU, ~0.15 mm, 8 s)
        self._wobble += (-self._wobble * self.dt / 8.0
                         + 0.15e-3 * math.sqrt(2.0 * self.dt / 8.0) * self.rng.standard_normal())
        self._pitch_wobble += (-self._pitch_wobble * self.dt / 2.0
                               + 0.002 * math.sqrt(2.0 * self.dt / 2.0) * self.rng.standard_normal())
        R = self.radius
        z_floor = self.surface_z - p.d_z + R  # drum centre height at the target depth
        vx = vz = 0.0
        end_t = p.seconds
        if end_t is not None and self.phase not in ("retract", "hold", "done") and self.t >= end_t - p.retract_s:
            self._enter("retract")
        if self.phase == "static":
            if self.t >= p.static_s:
                self._enter("approach" if p.start == "above" else "traverse")
                self.x_cut_start = x
        if self.phase == "approach":
            tx, tz = p.x_start, self.surface_z + R + 0.5e-3
            ex, ez = tx - x, tz - z
            vx = _clip(0.8 * ex, 3e-3)
            vz = _clip(0.8 * ez, 3e-3)
            if abs(ex) < 0.4e-3 and abs(ez) < 0.4e-3:
                self._enter("plunge")
                self.x_cut_start = x
        elif self.phase == "plunge":
            g = self._segment()
            if p.plunge_force is not None:
                err = 1.0 - self._force_lp / p.plunge_force
                self._plunge_s = min(max(self._plunge_s + err * self.dt / p.plunge_adapt_s, 0.05), 1.0)
                g *= self._plunge_s
            vz = -p.plunge_rate * g
            if p.entry == "ramp":  # sink while feeding: the cut deepens along the traverse
                vx = -p.feed * g
            else:
                vx = _clip(0.5 * (self.x_cut_start - x), 0.5e-3)
            if z <= z_floor + self._wobble * 0.5:
                self._enter("traverse")
        elif self.phase == "traverse":
            g = self._segment()
            vx = -p.feed * g
            vz = _clip(0.25 * (z_floor + self._wobble - z), 0.25e-3)
            if self.traverse_end_x is None:
                self.traverse_end_x = (self.x_cut_start if self.x_cut_start is not None else x) - p.d_x
            if x <= self.traverse_end_x:
                self._enter("retract")
        elif self.phase == "retract":
            dur = max(p.retract_s, 0.5)
            vz = (p.d_z + 0.010) / dur
            if self.t - self.phase_t0 >= dur:
                self._enter("hold")
        elif self.phase == "hold":
            limit = end_t if end_t is not None else self.phase_t0 + p.hold_end_s
            if self.t >= limit - 1e-9:
                self._enter("done")
        # human variability in the cutting phases
        if self.phase in ("plunge", "traverse"):
            if self._pause_left > 0.0:
                self._pause_left -= self.dt
                vx = vz * 0.0
                vz = 0.0
            elif self.rng.random() < p.pause_rate * self.dt:
                self._pause_left = float(self.rng.uniform(*p.pause_s))
            if self._reflex_left > 0.0:
                self._reflex_left -= self.dt
                vx = 1.5 * p.feed
                vz = 0.5e-3
            elif self._force_lp > p.force_limit:
                self._reflex_left = float(self.rng.uniform(0.5, 1.5))
                self._slow_left = 10.0
            if self._slow_left > 0.0:
                self._slow_left -= self.dt
                if self._reflex_left <= 0.0:
                    vx *= 0.7
        c0, c1 = self._v_cmd.tolist()
        k = self.dt / 0.15
        self._v_cmd = v_cmd = np.array([c0 + (vx - c0) * k, c1 + (vz - c1) * k])
        pitch_rate = _clip(-1.0 * (obs.tool_pitch - self._pitch_wobble), 0.01)
        return v_cmd.copy(), pitch_rate
