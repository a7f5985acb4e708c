"""Grinding of the gypsum block by the drum's teeth: height map, material removal, cutting wrench.

Geometry (base frame, metres). The drum (radius ``R``, width ``b``) turns about base +y at ``ω`` (100 RPM), so a
tooth at angle ``a`` sits at ``(c_x - R sin a, c_z - R cos a)`` and moves −x at the bottom (``a = 0``) and +z on the
front face (``a = π/2``); teeth only cut on the lower half ``|a| < π/2``. The drum spans the cut width, so the cut
surface is invariant in y across the slot and the height map is stored as an x-profile of ``n_x`` columns of width
``dx`` (0.5 mm); :meth:`GrindingModel.height_map` expands it to ``(n_x, n_y)`` over the block width (cells outside
the slot keep the original surface).

The drum carries many picks (``ToolParams.n_teeth``, 16–36 in the sessions) on a helix with uneven spacing and
tip-height runout; each pick cuts a kerf ``b·lacing/n`` wide, so its chip is ``λ = n/lacing`` times the slot-mean
chip of the y-averaged profile. Per physics step each tooth (pick) sweeps the columns its tip passes; the chip in a
column is ``h = H - z_tip`` and the column is cut down to the tip. The teeth follow the arm's *mean* path (the drum
pose smoothed with a 0.3 s time constant): the crushed zone and the tool's own compliance absorb the fast arm
vibration, which otherwise locks the tooth forces into an unrealistic bouncing impact cycle. Per tooth and step:

* chip area ``A = Σ h dx`` and mean chip thickness ``h_c = A / (R Δa)`` along the swept arc;
* tangential force (Kienzle, specific-energy form) ``F_t = g S b (k_c A/(R Δa) (λĥ/h0)^(-m_c) + k_te/λ)``
  where ``ĥ`` is the tooth's smoothed chip thickness, ``S`` the local block strength (spatially correlated
  log-normal field), ``g`` the tooth's per-pass log-normal gain (heterogeneity), times the size factor of the
  current chip fragment: gypsum breaks brittlely, so a pick's chip comes off as a sequence of fragments of random
  life (``chip_duration_s``) and log-normal size (``frag_cov``), a fraction ``chip_rate`` of them large breakouts
  (``chip_amp``) — the summed cutting force is a random sum of many short fracture pulses (shot noise) rather than
  a periodic tooth-pass train; limited by brittle fracture ``F_t <- S f_frac tanh(F_t / (S f_frac))`` (per pick);
  radial ``F_r = K_r F_t`` (pushes the drum out of the cut), axial ``F_a = ±K_a F_t`` (pick lean);
* the drum angle advances at the hydraulic motor's fluctuating, load-drooping speed (:class:`ToolParams`); a
  tooth pass can miss its engagement (``miss_prob``);
* an elastic (penalty) contact of the drum body (radius ``R - protrusion``, instantaneous pose) with uncut material;
* the summed wrench passes a critically damped 2nd-order low-pass (``contact_filter_hz``, pick-holder compliance).

The resulting wrench on the tool (force, and moment about the drum centre, base frame) is what the simulator applies
through ``xfrc_applied``.

Implementation: the state lives in float64 arrays (``height``, ``strength``, packed tooth/scalar state) and a step is
the compiled :func:`fdn_env.kernels.grinding_step`. The step's random draws (per-pass gains, chip fragments) come from
``self.rand`` (``random.Random``) pre-drawn in order into a buffer, so they are bitwise the stream the pure-Python
model drew. Parameters are packed at :meth:`GrindingModel.reset` (replace ``material``/``tool`` through ``reset``).
"""

from __future__ import annotations

import math
import random
from dataclasses import asdict, dataclass

import numpy as np

from fdn_env import kernels as _k

__all__ = ["MaterialParams", "ToolParams", "GrindingModel", "strength_field"]

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
_RBUF_SIZE = 4096  # pre-drawn random() values of the step stream
_RBUF_MIN_LEFT = 1024  # refill before a step / tick when fewer are left (a tick draws a few tens)
RANDOM_REFILL_AT = float(_RBUF_SIZE - _RBUF_MIN_LEFT)  # refill when the buffer cursor is past this


@dataclass(frozen=True)
class MaterialParams:
    """Gypsum block cutting parameters (SI).

    Attributes:
        strength_scale: session-level strength factor (soft 1, stiff ~3); multiplies ``k_c`` and ``k_te``.
        kc: Kienzle specific cutting force at h0 = 1 mm, Pa (N/m²).
        mc: Kienzle exponent (size effect), -.
        kte: edge (ploughing) force per unit width, N/m.
        kr: radial/tangential force ratio.  ka: axial/tangential force ratio.
        pass_cov: coefficient of variation of the per-tooth-pass log-normal gain.
        chip_rate: probability that a chip fragment is a brittle breakout of a large chunk.
        chip_amp: (lo, hi) uniform extra amplitude factor of a brittle breakout.
        chip_duration_s: (lo, hi) uniform life of one chip fragment (time from its start to its fracture), s.
        frag_cov: CoV of the log-normal (mean 1) size factor of each chip fragment (brittle, random fracture).
        field_cov: CoV of the spatial strength field.  field_corr_m: its correlation length, m.
        contact_stiffness: drum-body penalty stiffness per unit width and penetration, N/m² per m.
        contact_filter_hz: corner frequency of the critically damped 2nd-order low-pass between the tooth-tip
            forces and the wrench on the tool (pick-holder / crushed-zone compliance), Hz.
        engagement_tau_s: time constant of the drum-pose smoothing used for the tooth/chip geometry, s. The teeth
            follow the arm's mean path (the crushed zone and the tool's own compliance absorb the fast arm
            vibration), which keeps the tooth-pass forces from locking into a bouncing impact cycle; the elastic
            body contact uses the instantaneous pose.
        miss_prob: probability that a tooth pass misses its engagement (the pick slides over crushed material
            left by the previous pass); the pass gain is then multiplied by ``miss_gain``.
        fine_cov, fine_corr_m: CoV and correlation length [m] of a fine-scale strength field (grain / pore
            heterogeneity at the scale of one tooth pass), multiplied onto the slow field.
        fracture_force: brittle-fracture limit of the tangential force per tooth at unit strength, N (the chip
            breaks off): the tooth force saturates smoothly, ``F = F_cap tanh(F / F_cap)``, ``F_cap = S f_frac``.
    """

    strength_scale: float = 1.0
    kc: float = 16.0e6
    mc: float = 0.35
    kte: float = 300.0
    kr: float = 0.6
    ka: float = 0.15
    pass_cov: float = 0.5
    chip_rate: float = 0.03
    chip_amp: tuple[float, float] = (1.5, 3.0)
    chip_duration_s: tuple[float, float] = (0.010, 0.050)
    field_cov: float = 0.12
    field_corr_m: float = 0.02
    contact_stiffness: float = 2.5e9
    contact_filter_hz: float = 10.0
    engagement_tau_s: float = 0.3
    fracture_force: float = 75.0
    miss_prob: float = 0.06
    miss_gain: float = 0.15
    fine_cov: float = 0.15
    fine_corr_m: float = 1.0e-3
    frag_cov: float = 0.7

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        d = asdict(self)
        d["chip_amp"] = list(self.chip_amp)
        d["chip_duration_s"] = list(self.chip_duration_s)
        return d


@dataclass(frozen=True)
class ToolParams:
    """Grinder drum: radius [m], width [m], picks, speed [RPM], per-pick height runout [m], protrusion [m].

    A drum cutter carries many picks (``n_teeth``, 12–40) on a helix: pick ``k`` sits at the nominal angle
    ``2πk/n`` plus a Gaussian spacing error (``pitch_jitter`` [rad]), at ``y`` winding ``lacing`` times across the
    drum width per revolution, with a uniform tip-height (radius) error of ±``runout``. Each pick cuts a kerf of
    width ``b·lacing/n``, so every strip of the slot is cut by ``lacing`` picks per revolution and a pick's chip is
    ``λ = n/lacing`` times the slot-mean chip of the (y-averaged) height profile; a pick's spacing and height errors
    change only its own strip, so they enter the slot-mean profile divided by ``λ``.

    The drum is driven by a hydraulic motor, so its speed is not constant: ``ω = ω_nom (1 + w − slip·min(|M_y| /
    torque_ref, 2))``, with ``w`` an Ornstein-Uhlenbeck process of standard deviation ``speed_cov`` and correlation
    time ``speed_corr_s`` [s] (flow/pressure fluctuation of the motor circuit) and a load-dependent slip (leakage
    grows with the motor pressure, i.e. with the cutting torque ``M_y`` [Nm]): ``slip`` is the speed droop at
    ``torque_ref`` [Nm]. This decorrelates the tooth-pass phase within a fraction of a second.
    """

    radius: float = 0.075
    width: float = 0.040
    n_teeth: int = 24
    rpm: float = 100.0
    runout: float = 0.03e-3
    pitch_jitter: float = 0.06
    lacing: float = 4.0
    protrusion: float = 0.004
    speed_cov: float = 0.03
    speed_corr_s: float = 0.4
    slip: float = 0.03
    torque_ref: float = 40.0

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return asdict(self)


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
    """Height-map block + tooth cutting model. Call :meth:`reset` before :meth:`step`.

    Args:
        x0: block start (min x) in the base frame, m.  length: block length along x, m.
        top: original surface height, m.  half_width_y: block half width in y (for :meth:`height_map`), m.
        dx: column width, m.
    """

    def __init__(self, x0: float, length: float, top: float, half_width_y: float = 0.1, dx: float = 0.5e-3):
        if length <= 0 or dx <= 0:
            raise ValueError(f"GrindingModel: length and dx must be > 0, got {length}, {dx}")
        self.x0_nominal = float(x0)
        self.top_nominal = float(top)
        self.length = float(length)
        self.dx = float(dx)
        self.nx = int(round(length / dx))
        self.half_width_y = float(half_width_y)
        self.material = MaterialParams()
        self.tool = ToolParams()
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
        """Restore the pristine block (height map, strength field), tool state and RNG.

        Args:
            material, tool: parameters.  seed: RNG seed (strength field, pass gains, chipping).
            offset_x, offset_z: block pose offset, m.
            precut: optional ``(x_start, centre_x, centre_z)``: a slot left by an earlier pass of the drum from
                ``x_start`` back to a drum centre at (centre_x, centre_z) (short episodes start inside it), m.
        """
        self.material = material
        self.tool = tool
        self.x0 = self.x0_nominal + offset_x
        self.top = self.top_nominal + offset_z
        rng = np.random.default_rng(seed)
        self.rand = random.Random(int(rng.integers(0, 2**63 - 1)))
        field = strength_field(self.nx, self.dx, material.field_corr_m, material.field_cov, rng)
        if material.fine_cov > 0.0:
            field = field * strength_field(self.nx, self.dx, material.fine_corr_m, material.fine_cov, rng)
        self.strength = np.ascontiguousarray(material.strength_scale * field, dtype=np.float64)
        n = int(tool.n_teeth)
        self.n_teeth = n
        self.omega = tool.rpm * TWO_PI / 60.0
        self._gs = np.zeros(_k.GS_N)
        self._teeth = teeth = np.zeros((_k.T_N, n))
        self.angle = self.rand.uniform(-math.pi, math.pi)
        # spacing and tip-height errors act on the pick's own strip (shared with ``lacing`` picks per turn), i.e. on
        # the slot-mean (y-averaged) profile diluted by λ = n / lacing
        lam = max(n / tool.lacing, 1.0)
        teeth[_k.T_OFFSET] = [TWO_PI * k / n + self.rand.gauss(0.0, tool.pitch_jitter) / lam for k in range(n)]
        teeth[_k.T_RADIUS] = [tool.radius + self.rand.uniform(-1.0, 1.0) * tool.runout / lam for _ in range(n)]
        # helical lacing: the picks wind ``lacing`` times across the drum width per revolution
        teeth[_k.T_Y] = [tool.width * (((k + 0.5) * tool.lacing / n) % 1.0 - 0.5)
                         + self.rand.uniform(-0.04, 0.04) * tool.width for k in range(n)]
        teeth[_k.T_LEAN] = [1.0 if k % 2 == 0 else -1.0 for k in range(n)]
        height = [self.top] * self.nx
        removed = 0.0
        if precut is not None:
            x_start, pcx, pcz = precut
            R = max(self.tooth_radius.tolist())
            for i in range(self.nx):
                x = self.x0 + i * self.dx
                if x > x_start:
                    continue
                if x >= pcx:
                    z = pcz - R
                elif x > pcx - R:
                    z = pcz - math.sqrt(R * R - (x - pcx) ** 2)
                else:
                    continue
                if z < height[i]:
                    removed += (height[i] - z) * self.dx * tool.width
                    height[i] = z
        self.height = np.array(height, dtype=np.float64)
        self.removed_volume = removed
        s = math.sqrt(math.log(1.0 + material.pass_cov**2))
        self._gain_sigma = s
        self._gain_mu = -0.5 * s * s
        teeth[_k.T_GAIN] = [self.rand.lognormvariate(self._gain_mu, s) for _ in range(n)]
        teeth[_k.T_CHIP_SMOOTH] = 1e-4
        teeth[_k.T_CHIP_STEPS] = 0.0
        teeth[_k.T_CHIP_FACTOR] = 1.0
        teeth[_k.T_ENGAGED] = 0.0
        self.contact_recent = 0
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
        gp[_k.GP_FCAP] = material.fracture_force
        gp[_k.GP_ENG_TAU] = material.engagement_tau_s
        gp[_k.GP_CHIP_RATE] = material.chip_rate
        gp[_k.GP_CHIP_DUR_LO], gp[_k.GP_CHIP_DUR_HI] = material.chip_duration_s
        gp[_k.GP_CHIP_AMP_LO], gp[_k.GP_CHIP_AMP_HI] = material.chip_amp
        gp[_k.GP_GAIN_MU] = self._gain_mu
        gp[_k.GP_GAIN_SIGMA] = self._gain_sigma
        gp[_k.GP_FILTER_HZ] = material.contact_filter_hz
        gp[_k.GP_RADIUS] = tool.radius
        gp[_k.GP_PROTRUSION] = tool.protrusion
        gp[_k.GP_STIFFNESS] = material.contact_stiffness
        gp[_k.GP_N_TEETH] = n
        gp[_k.GP_R_MAX] = max(teeth[_k.T_RADIUS].tolist())
        gp[_k.GP_LENGTH] = self.length
        gp[_k.GP_TOP] = self.top
        if tool.speed_corr_s <= 0 or tool.torque_ref <= 0 or tool.speed_cov < 0:
            raise ValueError(f"GrindingModel.reset: ToolParams speed_corr_s={tool.speed_corr_s} and torque_ref="
                             f"{tool.torque_ref} must be > 0, speed_cov={tool.speed_cov} >= 0")
        gp[_k.GP_SPEED_COV] = tool.speed_cov
        gp[_k.GP_SPEED_TAU] = tool.speed_corr_s
        gp[_k.GP_SLIP] = tool.slip
        gp[_k.GP_TORQUE_REF] = tool.torque_ref
        gp[_k.GP_MISS_PROB] = material.miss_prob
        gp[_k.GP_MISS_GAIN] = material.miss_gain
        if tool.lacing <= 0 or material.frag_cov < 0:
            raise ValueError(f"GrindingModel.reset: ToolParams.lacing={tool.lacing} must be > 0 and "
                             f"MaterialParams.frag_cov={material.frag_cov} >= 0")
        gp[_k.GP_LACING] = tool.lacing
        fs = math.sqrt(math.log(1.0 + material.frag_cov**2))
        gp[_k.GP_FRAG_MU] = -0.5 * fs * fs
        gp[_k.GP_FRAG_SIGMA] = fs
        self._gs[_k.GS_SPEED] = self.rand.gauss(0.0, tool.speed_cov)
        self._gs[_k.GS_SPEED_RATIO] = 1.0
        self._gp = gp
        # the step's random draws, pre-drawn in order from ``self.rand`` (bitwise the same stream)
        self._rbuf = np.array([self.rand.random() for _ in range(_RBUF_SIZE)])

    def ensure_randoms(self) -> None:
        """Top up the pre-drawn random stream (call before a batch of steps; :meth:`step` does it itself)."""
        used = int(self._gs[_k.GS_RCURSOR])
        if used > RANDOM_REFILL_AT:
            rest = self._rbuf[used:]
            rnd = self.rand.random
            self._rbuf = np.concatenate([rest, np.array([rnd() for _ in range(used)])])
            self._gs[_k.GS_RCURSOR] = 0.0

    # ------------------------------------------------------------------ packed state views
    @property
    def angle(self) -> float:
        """Drum angle, rad."""
        return float(self._gs[_k.GS_ANGLE])

    @angle.setter
    def angle(self, value: float) -> None:
        self._gs[_k.GS_ANGLE] = value

    @property
    def removed_volume(self) -> float:
        """Material removed since reset (including a pre-cut slot), m³."""
        return float(self._gs[_k.GS_REMOVED])

    @removed_volume.setter
    def removed_volume(self, value: float) -> None:
        self._gs[_k.GS_REMOVED] = value

    @property
    def wrench(self) -> tuple[float, float, float, float, float, float]:
        """Last wrench on the tool (force [N], moment about the drum centre [Nm], base frame)."""
        return tuple(self._gs[_k.GS_WRENCH:_k.GS_WRENCH + 6].tolist())

    @property
    def tooth_offset(self) -> np.ndarray:
        """(n_teeth,) angular tooth offsets, rad (view)."""
        return self._teeth[_k.T_OFFSET]

    @property
    def tooth_radius(self) -> np.ndarray:
        """(n_teeth,) tooth tip radii, m (view)."""
        return self._teeth[_k.T_RADIUS]

    @property
    def tooth_y(self) -> np.ndarray:
        """(n_teeth,) tooth y positions on the drum, m (view)."""
        return self._teeth[_k.T_Y]

    @property
    def tooth_lean(self) -> np.ndarray:
        """(n_teeth,) pick lean signs ±1 (view)."""
        return self._teeth[_k.T_LEAN]

    @property
    def gain(self) -> np.ndarray:
        """(n_teeth,) current per-pass gains (view)."""
        return self._teeth[_k.T_GAIN]

    @property
    def chip_smooth(self) -> np.ndarray:
        """(n_teeth,) smoothed chip thickness, m (view)."""
        return self._teeth[_k.T_CHIP_SMOOTH]

    @property
    def chip_steps(self) -> np.ndarray:
        """(n_teeth,) remaining steps of a chipping event (view, float)."""
        return self._teeth[_k.T_CHIP_STEPS]

    @property
    def chip_factor(self) -> np.ndarray:
        """(n_teeth,) amplitude factor of the current chipping event (view)."""
        return self._teeth[_k.T_CHIP_FACTOR]

    @property
    def engaged_recent(self) -> np.ndarray:
        """(n_teeth,) steps since a tooth last cut, counting down from 6 (view, float)."""
        return self._teeth[_k.T_ENGAGED]

    # ------------------------------------------------------------------ queries
    def height_map(self) -> np.ndarray:
        """(n_x, n_y) surface heights [m]: the profile across the slot, the original surface outside it (copy)."""
        ny = max(int(round(2 * self.half_width_y / 0.005)), 3)
        y = -self.half_width_y + (np.arange(ny) + 0.5) * (2 * self.half_width_y / ny)
        inside = np.abs(y) <= 0.5 * self.tool.width
        out = np.full((self.nx, ny), self.top)
        out[:, inside] = self.height[:, None]
        return out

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
    def step(self, cx: float, cy: float, cz: float, h: float) -> tuple[float, float, float, float, float, float]:
        """Advance the drum by ``h`` [s] at centre (cx, cy, cz) [m]; returns the wrench on the tool (base frame).

        Returns:
            ``(fx, fy, fz, mx, my, mz)``: force [N] and moment about the drum centre [Nm].
        """
        if self._gs[_k.GS_RCURSOR] > RANDOM_REFILL_AT:
            self.ensure_randoms()
        gs = self._gs
        _k.grinding_step(self._gp, gs, self._teeth, self.height, self.strength, self._rbuf, float(cx), float(cz),
                         float(h))
        return tuple(gs[_k.GS_WRENCH:_k.GS_WRENCH + 6].tolist())

    def strength_at(self, x: float) -> float:
        """Block strength factor at ``x`` [m] (nearest column; 0 off the block)."""
        i = int((x - self.x0) / self.dx)
        if 0 <= i < self.nx:
            return self.strength[i]
        return 0.0
