"""Grinding of the gypsum block by the drum's teeth: height map, material removal, cutting wrench (pure Python).

Geometry (base frame, metres). The drum (radius ``R``, width ``b``) turns about base +y at ``ω`` (100 RPM), so a
tooth at angle ``a`` sits at ``(c_x - R sin a, c_z - R cos a)`` and moves −x at the bottom (``a = 0``) and +z on the
front face (``a = π/2``); teeth only cut on the lower half ``|a| < π/2``. The drum spans the cut width, so the cut
surface is invariant in y across the slot and the height map is stored as an x-profile of ``n_x`` columns of width
``dx`` (0.5 mm); :meth:`GrindingModel.height_map` expands it to ``(n_x, n_y)`` over the block width (cells outside
the slot keep the original surface).

Per physics step each tooth sweeps the columns its tip passes; the chip in a column is ``h = H - z_tip`` and the
column is cut down to the tip. The teeth follow the arm's *mean* path (the drum pose smoothed with a 0.3 s time
constant): the crushed zone and the tool's own compliance absorb the fast arm vibration, which otherwise locks the
tooth forces into an unrealistic bouncing impact cycle. Per tooth and step:

* chip area ``A = Σ h dx`` and mean chip thickness ``h_c = A / (R Δa)`` along the swept arc;
* tangential force (Kienzle, specific-energy form) ``F_t = g S b (k_c A/(R Δa) (ĥ/h0)^(-m_c) + k_te)`` where
  ``ĥ`` is the tooth's smoothed chip thickness, ``S`` the local block strength (spatially correlated log-normal
  field), ``g`` the tooth's per-pass log-normal gain (heterogeneity), times a chipping spike factor (Poisson
  events), limited by brittle fracture ``F_t <- S f_frac tanh(F_t / (S f_frac))``; radial ``F_r = K_r F_t``
  (pushes the drum out of the cut), axial ``F_a = ±K_a F_t`` (pick lean);
* an elastic (penalty) contact of the drum body (radius ``R - protrusion``, instantaneous pose) with uncut material;
* the summed wrench passes a critically damped 2nd-order low-pass (``contact_filter_hz``, pick-holder compliance).

The resulting wrench on the tool (force, and moment about the drum centre, base frame) is what the simulator applies
through ``xfrc_applied``.
"""

from __future__ import annotations

import math
import random
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["MaterialParams", "ToolParams", "GrindingModel", "strength_field"]

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi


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
        chip_rate: probability per engaged tooth step of a chipping event.
        chip_amp: (lo, hi) uniform amplitude factor of chipping events.
        chip_duration_s: (lo, hi) uniform duration of chipping events, s.
        field_cov: CoV of the spatial strength field.  field_corr_m: its correlation length, m.
        contact_stiffness: drum-body penalty stiffness per unit width and penetration, N/m² per m.
        contact_filter_hz: corner frequency of the critically damped 2nd-order low-pass between the tooth-tip
            forces and the wrench on the tool (pick-holder / crushed-zone compliance), Hz.
        engagement_tau_s: time constant of the drum-pose smoothing used for the tooth/chip geometry, s. The teeth
            follow the arm's mean path (the crushed zone and the tool's own compliance absorb the fast arm
            vibration), which keeps the tooth-pass forces from locking into a bouncing impact cycle; the elastic
            body contact uses the instantaneous pose.
        fracture_force: brittle-fracture limit of the tangential force per tooth at unit strength, N (the chip
            breaks off): the tooth force saturates smoothly, ``F = F_cap tanh(F / F_cap)``, ``F_cap = S f_frac``.
    """

    strength_scale: float = 1.0
    kc: float = 16.0e6
    mc: float = 0.35
    kte: float = 300.0
    kr: float = 0.6
    ka: float = 0.15
    pass_cov: float = 0.25
    chip_rate: float = 0.004
    chip_amp: tuple[float, float] = (1.3, 2.0)
    chip_duration_s: tuple[float, float] = (0.02, 0.06)
    field_cov: float = 0.12
    field_corr_m: float = 0.02
    contact_stiffness: float = 2.5e9
    contact_filter_hz: float = 10.0
    engagement_tau_s: float = 0.3
    fracture_force: float = 112.0

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        d = asdict(self)
        d["chip_amp"] = list(self.chip_amp)
        d["chip_duration_s"] = list(self.chip_duration_s)
        return d


@dataclass(frozen=True)
class ToolParams:
    """Grinder drum: radius [m], width [m], teeth, speed [RPM], per-tooth runout [m], tooth protrusion [m]."""

    radius: float = 0.075
    width: float = 0.040
    n_teeth: int = 3
    rpm: float = 100.0
    runout: float = 0.15e-3
    pitch_jitter: float = 0.06
    protrusion: float = 0.004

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
        self.strength = (material.strength_scale * strength_field(self.nx, self.dx, material.field_corr_m,
                                                                  material.field_cov, rng)).tolist()
        n = int(tool.n_teeth)
        self.n_teeth = n
        self.omega = tool.rpm * TWO_PI / 60.0
        self.angle = self.rand.uniform(-math.pi, math.pi)
        self.tooth_offset = [TWO_PI * k / n + self.rand.gauss(0.0, tool.pitch_jitter) for k in range(n)]
        self.tooth_radius = [tool.radius + self.rand.uniform(-1.0, 1.0) * tool.runout for _ in range(n)]
        self.tooth_y = [(0.25 if k % 2 == 0 else -0.25) * tool.width + self.rand.uniform(-0.08, 0.08) * tool.width
                        for k in range(n)]
        self.tooth_lean = [1.0 if k % 2 == 0 else -1.0 for k in range(n)]
        self.height = [self.top] * self.nx
        self.removed_volume = 0.0
        if precut is not None:
            x_start, pcx, pcz = precut
            R = max(self.tooth_radius)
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
                if z < self.height[i]:
                    self.removed_volume += (self.height[i] - z) * self.dx * tool.width
                    self.height[i] = z
        s = math.sqrt(math.log(1.0 + material.pass_cov**2))
        self._gain_sigma = s
        self._gain_mu = -0.5 * s * s
        self.gain = [self.rand.lognormvariate(self._gain_mu, s) for _ in range(n)]
        self.chip_smooth = [1e-4] * n
        self.chip_steps = [0] * n
        self.chip_factor = [1.0] * n
        self.engaged_recent = [0] * n
        self.contact_recent = 0
        self.wrench = (0.0,) * 6
        self._lp1 = [0.0] * 6
        self._lp2 = [0.0] * 6
        self._pose = None

    # ------------------------------------------------------------------ queries
    def height_map(self) -> np.ndarray:
        """(n_x, n_y) surface heights [m]: the profile across the slot, the original surface outside it (copy)."""
        ny = max(int(round(2 * self.half_width_y / 0.005)), 3)
        y = -self.half_width_y + (np.arange(ny) + 0.5) * (2 * self.half_width_y / ny)
        inside = np.abs(y) <= 0.5 * self.tool.width
        out = np.full((self.nx, ny), self.top)
        out[:, inside] = np.asarray(self.height)[:, None]
        return out

    def max_cut_depth(self) -> float:
        """Deepest point of the cut below the original surface, m."""
        return self.top - min(self.height)

    def column_x(self) -> np.ndarray:
        """(n_x,) x coordinate of each column [m]."""
        return self.x0 + self.dx * np.arange(self.nx)

    def surface_clearance(self, cx: float, cz: float) -> float:
        """Smallest vertical gap [m] between the drum circle (lower half) and the material (negative = overlap)."""
        R = max(self.tooth_radius)
        i0 = max(int(math.ceil((cx - R - self.x0) / self.dx)), 0)
        i1 = min(int(math.floor((cx + R - self.x0) / self.dx)), self.nx - 1)
        if i1 < i0:
            return math.inf
        x = self.x0 + self.dx * np.arange(i0, i1 + 1) - cx
        zc = cz - np.sqrt(np.maximum(R * R - x * x, 0.0))
        return float(np.min(zc - np.asarray(self.height[i0:i1 + 1])))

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
        mat = self.material
        body_cx, body_cz = cx, cz
        pose = self._pose
        if pose is None:
            pose = self._pose = [cx, cz]
        else:
            beta = h / (h + mat.engagement_tau_s)
            pose[0] += beta * (cx - pose[0])
            pose[1] += beta * (cz - pose[1])
        cx, cz = pose[0], pose[1]
        H = self.height
        S = self.strength
        dx = self.dx
        x0 = self.x0
        nx = self.nx
        rnd = self.rand
        da = self.omega * h
        a_prev_base = self.angle
        self.angle = a_prev_base + da
        if self.angle > math.pi:
            self.angle -= TWO_PI
        b = self.tool.width
        kc = mat.kc
        mc = mat.mc
        kte = mat.kte
        kr = mat.kr
        ka = mat.ka
        fcap = mat.fracture_force
        fx = fy = fz = mx = my = mz = 0.0
        inv_dx = 1.0 / dx
        for k in range(self.n_teeth):
            a0 = a_prev_base + self.tooth_offset[k]
            a0 = (a0 + math.pi) % TWO_PI - math.pi
            a1 = a0 + da
            if a1 <= -HALF_PI or a0 >= HALF_PI:
                continue
            if a0 < -HALF_PI:  # the tooth enters the lower half: a new pass
                self.gain[k] = rnd.lognormvariate(self._gain_mu, self._gain_sigma)
                a0 = -HALF_PI
            if a1 > HALF_PI:
                a1 = HALF_PI
            Rk = self.tooth_radius[k]
            x_hi = cx - Rk * math.sin(a0)
            x_lo = cx - Rk * math.sin(a1)
            i_lo = int(math.ceil((x_lo - x0) * inv_dx))
            i_hi = int(math.floor((x_hi - x0) * inv_dx))
            if i_lo < 0:
                i_lo = 0
            if i_hi > nx - 1:
                i_hi = nx - 1
            area = 0.0
            wsum = 0.0
            R2 = Rk * Rk
            for i in range(i_lo, i_hi + 1):
                d = x0 + i * dx - cx
                zt = cz - math.sqrt(R2 - d * d) if d * d < R2 else cz
                hh = H[i] - zt
                if hh > 0.0:
                    H[i] = zt
                    area += hh
                    wsum += hh * S[i]
            if area > 0.0:
                self.engaged_recent[k] = 6
                s_eff = wsum / area
                area *= dx
                arc = Rk * (a1 - a0)
                chip = area / arc
                cs = self.chip_smooth[k]
                cs += 0.3 * (chip - cs)
                self.chip_smooth[k] = cs
                self.removed_volume += area * b
                if self.chip_steps[k] <= 0 and rnd.random() < mat.chip_rate:
                    lo, hi = mat.chip_duration_s
                    self.chip_steps[k] = max(1, int(rnd.uniform(lo, hi) / h))
                    self.chip_factor[k] = rnd.uniform(*mat.chip_amp)
                ce = cs if cs > 2e-6 else 2e-6
                ft = s_eff * b * (kc * chip * (ce * 1e3) ** (-mc) + kte)
            elif self.engaged_recent[k] > 0:
                self.engaged_recent[k] -= 1
                s_eff = self.strength_at(cx)
                ft = s_eff * b * kte
            else:
                continue
            if self.chip_steps[k] > 0:
                self.chip_steps[k] -= 1
                ft *= self.chip_factor[k]
            ft *= self.gain[k]
            cap = fcap * s_eff if s_eff > 0.0 else fcap
            ft = cap * math.tanh(ft / cap)
            am = 0.5 * (a0 + a1)
            ca = math.cos(am)
            sa = math.sin(am)
            fr = kr * ft
            fxk = ft * ca + fr * sa
            fzk = -ft * sa + fr * ca
            fyk = ka * ft * self.tooth_lean[k]
            rx = -Rk * sa
            rz = -Rk * ca
            ry = self.tooth_y[k]
            fx += fxk
            fy += fyk
            fz += fzk
            mx += ry * fzk - rz * fyk
            my += rz * fxk - rx * fzk
            mz += rx * fyk - ry * fxk
        # elastic contact of the drum body with uncut material (rare: too fast a plunge or feed)
        fex, fez = self._body_contact(body_cx, body_cz)
        fx += fex
        fz += fez
        # pick-holder / crushed-zone compliance: critically damped 2nd-order low-pass (two equal 1st-order stages)
        alpha = h / (h + 1.0 / (TWO_PI * mat.contact_filter_hz * 1.554))
        l1 = self._lp1
        l2 = self._lp2
        raw = (fx, fy, fz, mx, my, mz)
        for j in range(6):
            l1[j] += alpha * (raw[j] - l1[j])
            l2[j] += alpha * (l1[j] - l2[j])
        self.wrench = (l2[0], l2[1], l2[2], l2[3], l2[4], l2[5])
        return self.wrench

    def strength_at(self, x: float) -> float:
        """Block strength factor at ``x`` [m] (nearest column; 0 off the block)."""
        i = int((x - self.x0) / self.dx)
        if 0 <= i < self.nx:
            return self.strength[i]
        return 0.0

    _BODY_ANGLES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25)

    def _body_contact(self, cx: float, cz: float) -> tuple[float, float]:
        """Penalty force [N] (x, z) of the drum body on material above its circle, sampled at a few angles."""
        Rb = self.tool.radius - self.tool.protrusion
        k = self.material.contact_stiffness * self.tool.width * Rb * 0.25
        fx = fz = 0.0
        for a in self._BODY_ANGLES:
            x = cx - Rb * math.sin(a)
            i = int((x - self.x0) / self.dx)
            if 0 <= i < self.nx:
                pen = self.height[i] - (cz - Rb * math.cos(a))
                if pen > 0.0:
                    f = k * pen * self.strength[i]
                    fx += f * math.sin(a)
                    fz += f * math.cos(a)
        return fx, fz
