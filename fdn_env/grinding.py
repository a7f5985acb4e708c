"""Grinding of the gypsum block by the drum's picks: kerf height maps, material removal, cutting wrench.

Geometry (base frame, metres). The drum (radius ``R``, width ``b``) turns about base +y at ``ω`` (100 RPM), so a
pick at angle ``a`` sits at ``(c_x - r sin a, c_z - r cos a)`` relative to the drum centre ``c`` and moves −x at the
bottom (``a = 0``) and +z on the front face (``a = π/2``); picks cut only on the lower half ``|a| < π/2``.

The drum carries ``n_strips × lacing`` picks on a helix: pick ``k`` sits at the nominal angle ``2πk/n`` (plus a
spacing error) in kerf strip ``k mod n_strips`` of width ``b / n_strips``, so every strip is cut by ``lacing``
picks per revolution. Each strip has its own surface profile along x (``height``, (n_strips, n_x), columns of
``dx`` = 0.5 mm): a pick cuts the surface the previous pick of its strip left, at its actual tip position — the
drum's real path, vibration included — so the chip thickness carries the regenerative coupling between the arm's
vibration and the cut.

Per pick and physics step (:func:`fdn_env.kernels.grinding_step`):

* uncut chip normal to the path ``h = (H(x_tip) - z_tip) cos a`` on the pre-pass surface (piecewise linear between
  columns); each column the tip crosses is cut down to the tip path (material removal);
* tangential force (Kienzle) ``F_t = g S w (k_c h (max(h, h_e)/h0)^(-m_c) + k_te min(h/h_e, 1))`` with ``w`` the
  kerf width, ``S`` the local strength (slow and fine log-normal fields), ``g`` the pick's per-pass log-normal
  gain (heterogeneity between passes); the size effect is capped below the edge radius ``h_e`` so the force
  stays Lipschitz in the chip;
* radial thrust ``F_r = K_r F_t + C_pd S w v_n / v_c`` — the second term is process damping (flank indentation of
  the wavy surface, ``v_n`` the drum's velocity into the material, ``v_c`` the cutting speed), the physical
  stabiliser of regenerative cutting at low cutting speed; axial ``F_a = ±K_a F_t`` (pick lean);
* the forces are integrated exactly over the arc the pick sweeps in the step (trapezoid with a node at every
  column crossed), so the result is a time average in physical time, not a per-step sample.

The drum angle advances at the hydraulic drum motor's speed: ``ω = ω_nom (1 + w(t) − slip·min(|M_y|/M_ref, 2))``
with ``w`` an Ornstein-Uhlenbeck flow fluctuation. The drum body (radius ``R − protrusion``) meets uncut material
through an elastic, damped contact — a safety stop that the picks normally prevent by removing the material first.
No filter acts on the wrench: its spectrum is what the picks, the strength fields and the arm's dynamics make of it.

Random draws are counter-based (:func:`fdn_env.kernels.event_normal`): a pass's gain depends only on (seed, pick,
pass number), so the physics step size does not change which random number an event gets.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from fdn_env import kernels as _k

__all__ = ["MaterialParams", "ToolParams", "GrindingModel", "strength_field", "DRUM_PATHS"]

TWO_PI = 2.0 * math.pi
#: where the cutting quadrature puts the drum centre within a physics step (``GrindingModel(drum_path=...)``):
#: "hold" at its step-start position, "linear" moving along its last-step velocity (a first-order hold)
DRUM_PATHS = ("hold", "linear")


@dataclass(frozen=True)
class MaterialParams:
    """Gypsum block cutting parameters (SI). Source classes and ranges in ``docs/physics_parameters.md``.

    Attributes:
        strength_scale: session-level strength factor (soft 1, stiff ~3: UCS ratio of the two plaster mixes);
            multiplies ``k_c`` and ``k_te``.
        kc: Kienzle specific cutting force at h0 = 1 mm, Pa (N/m²).
        mc: Kienzle exponent (size effect), -.
        kte: edge (ploughing) force per unit width, N/m.
        kr: radial/tangential force ratio.  ka: axial/tangential force ratio.
        edge_radius: chip thickness below which the size effect is capped (cutting-edge radius), m.
        process_damping: flank-indentation process-damping coefficient ``C_pd``, N/m (force per unit kerf width
            per unit ratio of the normal vibration velocity to the cutting speed).
        flank_damping: flank-interference coefficient, N/m: extra radial force per unit kerf width per unit of the
            path slope beyond the clearance angle (the flank indents the wavy surface).
        clearance_angle: pick clearance (relief) angle, expressed as its tangent, -.
        pass_cov: coefficient of variation of the per-pass log-normal force gain (rock heterogeneity).
        field_cov: CoV of the slow spatial strength field.  field_corr_m: its correlation length, m.
        fine_cov, fine_corr_m: CoV and correlation length [m] of the grain-scale strength field (per strip).
        contact_stiffness: drum-body contact stiffness per unit width and arc length, N/m³ (N per m of
            penetration per m² of contact).
        body_damping: drum-body contact damping per unit width and arc length, N·s/m³.
    """

    strength_scale: float = 1.0
    kc: float = 16.0e6
    mc: float = 0.35
    kte: float = 300.0
    kr: float = 0.6
    ka: float = 0.15
    edge_radius: float = 20.0e-6
    process_damping: float = 1.0e6
    flank_damping: float = 2.0e6
    clearance_angle: float = 0.10
    pass_cov: float = 0.25
    field_cov: float = 0.15
    field_corr_m: float = 0.02
    fine_cov: float = 0.10
    fine_corr_m: float = 1.0e-3
    contact_stiffness: float = 2.0e8  # explicit-stable (2e10 made the coupling blow up)
    body_damping: float = 2.0e7

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return asdict(self)


@dataclass(frozen=True)
class ToolParams:
    """Grinder drum: radius [m], width [m], picks, speed [RPM], tip-height runout [m], protrusion [m].

    ``n_strips`` kerf strips of width ``width / n_strips``, each cut by ``lacing`` picks per revolution
    (``n_teeth = n_strips × lacing`` picks on a helix), with a Gaussian angular spacing error ``pitch_jitter`` [rad]
    and a uniform tip-radius error of ±``runout`` [m] per pick.

    The drum's hydraulic motor: ``ω = ω_nom (1 + w − slip·min(|M_y| / torque_ref, 2))``, ``w`` an
    Ornstein-Uhlenbeck process of standard deviation ``speed_cov`` and correlation time ``speed_corr_s`` [s]
    (flow/pressure fluctuation of the motor circuit), ``slip`` the speed droop at ``torque_ref`` [Nm] (leakage grows
    with the motor pressure).

    The defaults (2 strips × 3 picks, runout 0.05 mm) are a minimal layout for tests and direct use of
    :class:`GrindingModel`; :func:`fdn_env.sessions.sample_session` draws the session drums (5–7 strips × 5–7 picks,
    runout 0.2–0.5 mm).
    """

    radius: float = 0.075
    width: float = 0.040
    n_strips: int = 2
    lacing: int = 3
    rpm: float = 100.0
    runout: float = 0.05e-3
    pitch_jitter: float = 0.03
    protrusion: float = 0.004
    speed_cov: float = 0.03
    speed_corr_s: float = 0.4
    slip: float = 0.03
    torque_ref: float = 40.0

    @property
    def n_teeth(self) -> int:
        """Number of picks on the drum."""
        return int(self.n_strips) * int(self.lacing)

    def as_dict(self) -> dict:
        """JSON-serialisable parameters (``n_teeth`` included)."""
        d = asdict(self)
        d["n_teeth"] = self.n_teeth
        return d


def strength_field(n: int, dx: float, corr_m: float, cov: float, rng: np.random.Generator) -> np.ndarray:
    """A smooth log-normal field of mean 1 and coefficient of variation ``cov`` along ``n`` cells of ``dx`` [m].

    Gaussian-smoothed white noise with correlation length ``corr_m`` [m]; returns (n,) float64.
    """
    if n < 1 or dx <= 0 or corr_m <= 0 or cov < 0:
        raise ValueError(f"strength_field: invalid n={n}, dx={dx}, corr_m={corr_m}, cov={cov}")
    sigma_cells = max(corr_m / dx, 1.0)
    half = int(4 * sigma_cells)
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_cells) ** 2)
    noise = rng.standard_normal(n + 2 * half)
    smooth = np.convolve(noise, kernel / np.sqrt(np.sum(kernel**2)), mode="valid")[:n]
    s = math.sqrt(math.log(1.0 + cov * cov))
    return np.exp(s * smooth - 0.5 * s * s)


class GrindingModel:
    """Kerf height maps + pick cutting model. Call :meth:`reset` before :meth:`step`.

    Args:
        x0: block start (min x) in the base frame, m.  length: block length along x, m.
        top: original surface height, m.  half_width_y: block half width in y (for :meth:`height_map`), m.
        dx: column width, m.
        drum_path: where the picks' tip path puts the drum centre within a step (:data:`DRUM_PATHS`): ``"hold"``
            keeps it at the position passed to :meth:`step` (the tip path jumps by v·h from step to step),
            ``"linear"`` moves it from there along the velocity of the last step (a continuous tip path: a vibrating
            drum's chip is resolved at a larger step).
    """

    def __init__(self, x0: float, length: float, top: float, half_width_y: float = 0.1, dx: float = 0.5e-3,
                 drum_path: str = "hold"):
        if length <= 0 or dx <= 0:
            raise ValueError(f"GrindingModel: length and dx must be > 0, got {length}, {dx}")
        if drum_path not in DRUM_PATHS:
            raise ValueError(f"GrindingModel: drum_path must be one of {DRUM_PATHS}, got {drum_path!r}")
        self.drum_path = drum_path
        self.x0_nominal = float(x0)
        self.top_nominal = float(top)
        self.length = float(length)
        self.dx = float(dx)
        self.nx = int(round(length / dx))
        self.half_width_y = float(half_width_y)
        self.reset(MaterialParams(), ToolParams(), seed=0)

    # ------------------------------------------------------------------ setup
    def reset(
        self,
        material: MaterialParams,
        tool: ToolParams,
        seed: int,
        offset_x: float = 0.0,
        offset_z: float = 0.0,
        precut: tuple[float, float, float] | None = None,
    ) -> None:
        """Restore the pristine block (height maps, strength fields), tool state and random streams.

        Args:
            material, tool: parameters.  seed: seed of the fields, the pick layout and the event streams.
            offset_x, offset_z: block pose offset, m.
            precut: optional ``(x_start, centre_x, centre_z)``: a slot left by an earlier pass of the drum from
                ``x_start`` back to a drum centre at (centre_x, centre_z) (short episodes start inside it), m.
        """
        if tool.n_strips < 1 or tool.lacing < 1:
            raise ValueError(f"GrindingModel.reset: ToolParams n_strips={tool.n_strips} and lacing={tool.lacing} "
                             "must be >= 1")
        if tool.speed_corr_s <= 0 or tool.torque_ref <= 0 or tool.speed_cov < 0:
            raise ValueError(f"GrindingModel.reset: ToolParams speed_corr_s={tool.speed_corr_s} and torque_ref="
                             f"{tool.torque_ref} must be > 0, speed_cov={tool.speed_cov} >= 0")
        if not (material.edge_radius > 0 and material.pass_cov >= 0 and material.process_damping >= 0):
            raise ValueError(f"GrindingModel.reset: MaterialParams edge_radius={material.edge_radius} must be > 0, "
                             f"pass_cov={material.pass_cov} and process_damping={material.process_damping} >= 0")
        self.material = material
        self.tool = tool
        self.x0 = self.x0_nominal + offset_x
        self.top = self.top_nominal + offset_z
        rng = np.random.default_rng(seed)
        ns = int(tool.n_strips)
        self.n_strips = ns
        slow = strength_field(self.nx, self.dx, material.field_corr_m, material.field_cov, rng)
        fine = np.stack([strength_field(self.nx, self.dx, material.fine_corr_m, material.fine_cov, rng)
                         for _ in range(ns)]) if material.fine_cov > 0 else np.ones((ns, self.nx))
        self.strength = np.ascontiguousarray(material.strength_scale * slow[None, :] * fine, dtype=np.float64)
        n = tool.n_teeth
        self.n_teeth = n
        self.omega = tool.rpm * TWO_PI / 60.0
        self._gs = np.zeros(_k.GS_N)
        self._teeth = teeth = np.zeros((_k.T_N, n))
        k = np.arange(n)
        teeth[_k.T_OFFSET] = TWO_PI * k / n + rng.normal(0.0, tool.pitch_jitter, n)
        teeth[_k.T_RADIUS] = tool.radius + rng.uniform(-1.0, 1.0, n) * tool.runout
        teeth[_k.T_STRIP] = k % ns
        teeth[_k.T_Y] = tool.width * ((k % ns + 0.5) / ns - 0.5)
        teeth[_k.T_LEAN] = np.where((k // ns) % 2 == 0, 1.0, -1.0)
        teeth[_k.T_PASS] = np.nan  # no pass drawn yet
        teeth[_k.T_LAST_I] = -1.0
        self._gs[_k.GS_ANGLE] = rng.uniform(-math.pi, math.pi)
        height = np.full((ns, self.nx), self.top)
        removed = 0.0
        if precut is not None:
            x_start, pcx, pcz = precut
            r = float(teeth[_k.T_RADIUS].max())
            x = self.x0 + self.dx * np.arange(self.nx)
            z = np.full(self.nx, np.inf)
            flat = (x <= x_start) & (x >= pcx)
            z[flat] = pcz - r
            front = (x < pcx) & (x > pcx - r)
            z[front] = pcz - np.sqrt(r * r - (x[front] - pcx) ** 2)
            cut = np.minimum(height, z[None, :])
            removed = float(np.sum(height - cut) * self.dx * tool.width / ns)
            height = cut
        self.height = np.ascontiguousarray(height)
        s = math.sqrt(math.log(1.0 + material.pass_cov**2))
        gp = np.zeros(_k.GP_N)
        gp[_k.GP_X0] = self.x0
        gp[_k.GP_DX] = self.dx
        gp[_k.GP_NX] = self.nx
        gp[_k.GP_OMEGA] = self.omega
        gp[_k.GP_WIDTH] = tool.width
        gp[_k.GP_KC] = material.kc
        gp[_k.GP_MC] = material.mc
        gp[_k.GP_KTE] = material.kte
        gp[_k.GP_KR] = material.kr
        gp[_k.GP_KA] = material.ka
        gp[_k.GP_H_EDGE] = material.edge_radius
        gp[_k.GP_PD] = material.process_damping
        gp[_k.GP_N_STRIPS] = ns
        gp[_k.GP_RADIUS] = tool.radius
        gp[_k.GP_PROTRUSION] = tool.protrusion
        gp[_k.GP_STIFFNESS] = material.contact_stiffness
        gp[_k.GP_BODY_DAMPING] = material.body_damping
        gp[_k.GP_N_TEETH] = n
        gp[_k.GP_R_MAX] = float(teeth[_k.T_RADIUS].max())
        gp[_k.GP_LENGTH] = self.length
        gp[_k.GP_TOP] = self.top
        gp[_k.GP_SPEED_COV] = tool.speed_cov
        gp[_k.GP_SPEED_TAU] = tool.speed_corr_s
        gp[_k.GP_SLIP] = tool.slip
        gp[_k.GP_TORQUE_REF] = tool.torque_ref
        gp[_k.GP_GAIN_MU] = -0.5 * s * s
        gp[_k.GP_GAIN_SIGMA] = s
        gp[_k.GP_SEED] = float(int(rng.integers(0, 2**31 - 1)))
        gp[_k.GP_SPEED_GRID] = 0.005
        gp[_k.GP_FLANK] = material.flank_damping
        gp[_k.GP_CLEARANCE] = material.clearance_angle
        gp[_k.GP_DRUM_PATH] = float(DRUM_PATHS.index(self.drum_path))
        self._gp = gp
        gs = self._gs
        gs[_k.GS_REMOVED] = removed
        gs[_k.GS_SPEED_RATIO] = 1.0
        gs[_k.GS_SPEED_W0] = tool.speed_cov * float(_k.event_normal(int(gp[_k.GP_SEED]), 0, 0))
        phi = math.exp(-gp[_k.GP_SPEED_GRID] / tool.speed_corr_s)
        gs[_k.GS_SPEED_W1] = phi * gs[_k.GS_SPEED_W0] + tool.speed_cov * math.sqrt(1.0 - phi * phi) * float(
            _k.event_normal(int(gp[_k.GP_SEED]), 0, 1))

    # ------------------------------------------------------------------ packed state views
    @property
    def angle(self) -> float:
        """Drum angle (unwrapped), rad."""
        return float(self._gs[_k.GS_ANGLE])

    @property
    def removed_volume(self) -> float:
        """Material removed since reset (including a pre-cut slot), m³."""
        return float(self._gs[_k.GS_REMOVED])

    @property
    def wrench(self) -> tuple[float, float, float, float, float, float]:
        """Last step-averaged wrench on the drum (force [N], moment about the drum centre [Nm], base frame)."""
        return tuple(self._gs[_k.GS_WRENCH:_k.GS_WRENCH + 6].tolist())

    @property
    def speed_ratio(self) -> float:
        """Last drum speed / nominal speed, -."""
        return float(self._gs[_k.GS_SPEED_RATIO])

    @property
    def engaged_picks(self) -> int:
        """Number of picks that cut in the last step."""
        return int(self._gs[_k.GS_ENGAGED])

    @property
    def tooth_radius(self) -> np.ndarray:
        """(n_teeth,) pick tip radii, m (view)."""
        return self._teeth[_k.T_RADIUS]

    @property
    def gain(self) -> np.ndarray:
        """(n_teeth,) current per-pass gains (view)."""
        return self._teeth[_k.T_GAIN]

    # ------------------------------------------------------------------ queries
    def height_map(self) -> np.ndarray:
        """(n_x, n_y) surface heights [m]: the kerf-strip profiles across the slot, the original surface outside it
        (5 mm cells in y; copy)."""
        ny = max(int(round(2 * self.half_width_y / 0.005)), 3)
        y = -self.half_width_y + (np.arange(ny) + 0.5) * (2 * self.half_width_y / ny)
        out = np.full((self.nx, ny), self.top)
        half = 0.5 * self.tool.width
        inside = np.abs(y) <= half
        strip = np.clip(((y[inside] + half) / self.tool.width * self.n_strips).astype(int), 0, self.n_strips - 1)
        out[:, inside] = self.height[strip].T
        return out

    def profile(self) -> np.ndarray:
        """(n_x,) slot-mean surface profile (mean over the kerf strips), m."""
        return self.height.mean(axis=0)

    def max_cut_depth(self) -> float:
        """Deepest point of the cut below the original surface, m."""
        return float(self.top - self.height.min())

    def column_x(self) -> np.ndarray:
        """(n_x,) x coordinate of each column [m]."""
        return self.x0 + self.dx * np.arange(self.nx)

    def surface_clearance(self, cx: float, cz: float) -> float:
        """Smallest vertical gap [m] between the drum circle (lower half) and the material (negative = overlap)."""
        return float(_k.surface_clearance(self._gp, self.height, float(cx), float(cz)))

    def depth_below_surface(self, cx: float, cz: float) -> float:
        """Drum bottom depth below the original surface [m] (0 when above it or off the block)."""
        if not (self.x0 <= cx <= self.x0 + self.length):
            return 0.0
        return max(0.0, self.top - (cz - self.tool.radius))

    # ------------------------------------------------------------------ dynamics
    def step(self, cx: float, cz: float, h: float) -> tuple[float, float, float, float, float, float]:
        """Advance the drum by ``h`` [s] at centre (cx, cz) [m] (base x–z); returns the wrench on the drum.

        Returns:
            ``(fx, fy, fz, mx, my, mz)``: step-averaged force [N] and moment about the drum centre [Nm], base frame.
        """
        if not h > 0:
            raise ValueError(f"GrindingModel.step: h must be > 0 s, got {h!r}")
        _k.grinding_step(self._gp, self._gs, self._teeth, self.height, self.strength, float(cx), float(cz), float(h))
        return self.wrench

    def strength_at(self, x: float) -> float:
        """Slot-mean block strength factor at ``x`` [m] (nearest column; 0 off the block)."""
        i = int((x - self.x0) / self.dx)
        if 0 <= i < self.nx:
            return float(self.strength[:, i].mean())
        return 0.0
