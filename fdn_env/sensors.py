"""100 Hz sensor models: anti-alias decimation from the physics rate, encoder, Δp transducer and F/T imperfections.

All randomness comes from the ``numpy.random.Generator`` handed in, so a seed fixes every reading.

* Decimation: a causal windowed-sinc FIR (``n_taps`` over the last two control ticks, cut-off ``cutoff_hz``)
  applied to the 1 kHz signals, sampled once per tick (:class:`Decimator`).
* Encoders: offset (per episode) + quantisation to ``counts_per_rev``.
* Δp sensing chain: the transducers sit at the valve block, so each joint's true chamber Δp is first seen through
  its hydraulic line (hose + pipe): a second-order low-pass (natural frequency ``line_hz``, damping ``line_zeta``,
  per joint, exact zero-order-hold discretisation at the tick rate; attenuation and phase lag above a few Hz, a
  resonance peak for low damping). The transducer then adds offset + white noise + a residual of the supply
  pulsation aliased by the 100 Hz logger (``ripple_pa`` at ``ripple_hz``, random phase per joint) and the logger
  quantises (16 bit over 0–40 MPa). ``line_hz = ()`` (or any entry ``<= 0``) makes that joint's line transparent.
* F/T (HBK MCS10, BG2-025 class full scale 5 kN / 350 Nm): per-episode bias, slow random-walk drift, white noise,
  in the sensor frame.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["SensorParams", "SensorSuite", "Decimator", "fir_taps", "line_coefficients"]


@dataclass(frozen=True)
class SensorParams:
    """Sensor imperfections (SI). ``*_fs`` are full scales used to size bias/noise."""

    counts_per_rev: int = 2**20
    encoder_offset_std: float = math.radians(0.02)
    dp_offset_std: float = 0.03e6
    dp_noise_std: float = 0.012e6
    dp_lsb: float = 40.0e6 / 2**16
    ft_force_fs: float = 5000.0
    ft_moment_fs: float = 350.0
    ft_bias_frac: float = 0.003
    ft_noise_frac: float = 0.0003
    ft_drift_frac_per_sqrt_s: float = 0.00001
    hold_displacement: float = 1.5e-5
    line_hz: tuple[float, ...] = (7.0,) * 6
    line_zeta: tuple[float, ...] = (0.7,) * 6
    ripple_pa: float = 0.0
    ripple_hz: float = 225.0

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        d = asdict(self)
        d["line_hz"] = list(self.line_hz)
        d["line_zeta"] = list(self.line_zeta)
        return d


def line_coefficients(line_hz: tuple[float, ...], line_zeta: tuple[float, ...], n: int, dt: float) -> np.ndarray:
    """ZOH-discretised second-order line low-pass of ``n`` joints, shape (n, 6): ``a00 a01 a10 a11 b0 b1``.

    State ``x = [y, dy/dt]`` of ``y'' + 2 ζ ω y' + ω² y = ω² u`` (unit DC gain); a joint whose ``line_hz`` entry is
    missing or ``<= 0`` gets the identity line (``y = u``, coefficients ``0 0 0 0 1 0``).
    """
    from scipy.linalg import expm

    if dt <= 0:
        raise ValueError(f"line_coefficients: dt must be > 0 s, got {dt}")
    c = np.zeros((n, 6))
    for i in range(n):
        hz = float(line_hz[i]) if i < len(line_hz) else 0.0
        if hz <= 0.0:
            c[i, 4] = 1.0
            continue
        zeta = float(line_zeta[i]) if i < len(line_zeta) else 0.7
        if not zeta > 0.0:
            raise ValueError(f"SensorParams.line_zeta[{i}] must be > 0, got {zeta}")
        w = 2.0 * math.pi * hz
        m = np.zeros((3, 3))
        m[0, 1] = 1.0
        m[1, 0] = -w * w
        m[1, 1] = -2.0 * zeta * w
        m[1, 2] = w * w
        e = expm(m * dt)
        c[i] = (e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2])
    return c


def fir_taps(n_taps: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """Unit-gain Hamming-windowed sinc low-pass FIR taps, oldest sample first, shape (n_taps,)."""
    if n_taps < 2 or not 0 < cutoff_hz < 0.5 * fs_hz:
        raise ValueError(f"fir_taps: need n_taps >= 2 and 0 < cutoff_hz < fs/2, got {n_taps}, {cutoff_hz}, {fs_hz}")
    n = np.arange(n_taps) - 0.5 * (n_taps - 1)
    h = np.sinc(2.0 * cutoff_hz / fs_hz * n) * np.hamming(n_taps)
    return h / h.sum()


class Decimator:
    """Anti-alias + decimation of ``n_channels`` signals from ``n_sub`` physics steps per tick to one sample.

    Write each physics step's values with :meth:`push` (row ``k`` of the current tick), then :meth:`output`.
    """

    def __init__(self, n_sub: int, n_channels: int, cutoff_hz: float, physics_hz: float):
        self.n_sub = int(n_sub)
        self.taps = fir_taps(2 * self.n_sub, cutoff_hz, physics_hz)
        self.buf = np.zeros((2 * self.n_sub, n_channels))

    def fill(self, row: np.ndarray | list[float]) -> None:
        """Fill the whole history with one value (steady state at reset)."""
        self.buf[:] = np.asarray(row, dtype=float)[None, :]

    def output(self) -> np.ndarray:
        """Filtered sample of the tick just completed (fresh array); shifts the history."""
        y = self.taps @ self.buf
        self.buf[: self.n_sub] = self.buf[self.n_sub:]
        return y


class SensorSuite:
    """Per-episode sensor imperfections; call the methods once per 100 Hz tick.

    The white-noise draws come from ``rng`` in blocks of standard normals consumed in order, which gives exactly
    the values of drawing them one call at a time (``rng.normal(0, s, n) == s * rng.standard_normal(n)``).
    """

    _BLOCK = 1800  # standard normals drawn at a time (100 ticks of 18)

    def __init__(self, params: SensorParams, rng: np.random.Generator, n_joints: int = 6):
        self.params = params
        self.rng = rng
        self.encoder_res = 2.0 * math.pi / params.counts_per_rev
        self.encoder_offset = rng.normal(0.0, params.encoder_offset_std, n_joints)
        self.dp_offset = rng.normal(0.0, params.dp_offset_std, n_joints)
        fs = np.array([params.ft_force_fs] * 3 + [params.ft_moment_fs] * 3)
        self.ft_fs = fs
        self.ft_bias = rng.uniform(-1.0, 1.0, 6) * params.ft_bias_frac * fs
        self.ft_drift = np.zeros(6)
        self.ripple_phase = rng.uniform(0.0, 2.0 * math.pi, n_joints)
        self._z = np.empty(0)
        self._zi = 0
        self._line_c: np.ndarray | None = None  # (n, 6) line coefficients, set on the first Δp reading
        self.line_state = np.zeros((n_joints, 2))  # [y, dy/dt] per joint, Pa and Pa/s
        self._line_dt = 0.0
        self._tick = 0

    def _ensure_line(self, dp: np.ndarray, dt: float) -> np.ndarray:
        """Line coefficients (n, 6) for tick ``dt``; before the first reading, the lines start in steady state."""
        if self._line_c is None or self._line_dt != dt:
            self._line_c = line_coefficients(self.params.line_hz, self.params.line_zeta, dp.shape[0], dt)
            self._line_dt = dt
        if self._tick == 0:
            self.line_state[:, 0] = dp
            self.line_state[:, 1] = 0.0
        return self._line_c

    def _line_step(self, dp: np.ndarray, dt: float) -> np.ndarray:
        """Advance the hydraulic-line states one tick with chamber Δp ``dp`` (n,); return the line outputs (n,)."""
        c = self._ensure_line(dp, dt)
        x = self.line_state
        y0 = c[:, 0] * x[:, 0] + c[:, 1] * x[:, 1] + c[:, 4] * dp
        y1 = c[:, 2] * x[:, 0] + c[:, 3] * x[:, 1] + c[:, 5] * dp
        x[:, 0] = y0
        x[:, 1] = y1
        return y0.copy()

    def _normals(self, n: int) -> np.ndarray:
        """The next ``n`` standard normals of ``rng`` (a view into the pre-drawn block)."""
        i = self._zi
        if i + n > self._z.shape[0]:
            self._z = np.concatenate([self._z[i:], self.rng.standard_normal(max(self._BLOCK, n))])
            i = 0
        self._zi = i + n
        return self._z[i:i + n]

    def encoders(self, q: np.ndarray) -> np.ndarray:
        """Quantised encoder reading of joint angles ``q`` (6,) rad."""
        return np.round((q + self.encoder_offset) / self.encoder_res) * self.encoder_res

    def pressures(self, dp: np.ndarray, dt: float = 0.01) -> np.ndarray:
        """Δp reading (6,) Pa of true chamber differential pressures ``dp`` (6,) Pa, one tick of ``dt`` s."""
        p = self.params
        line = self._line_step(dp, dt)
        wt = 2.0 * math.pi * p.ripple_hz * (self._tick * dt)
        self._tick += 1
        ripple = p.ripple_pa * np.sin(wt + self.ripple_phase[: dp.shape[0]])
        noisy = line + self.dp_offset + ripple + (0.0 + p.dp_noise_std * self._normals(dp.shape[0]))
        return np.round(noisy / p.dp_lsb) * p.dp_lsb

    def dp_noise_rms(self) -> float:
        """Total broadband Δp reading noise, Pa rms: white + aliased ripple + quantisation (offset excluded)."""
        p = self.params
        return math.sqrt(p.dp_noise_std**2 + 0.5 * p.ripple_pa**2 + p.dp_lsb**2 / 12.0)

    def force_torque(self, wrench_sensor: np.ndarray, dt: float) -> np.ndarray:
        """F/T reading (6,) in the sensor frame (N, Nm) from the anti-aliased true sensor-frame wrench."""
        p = self.params
        self.ft_drift += (0.0 + p.ft_drift_frac_per_sqrt_s * math.sqrt(dt) * self._normals(6)) * self.ft_fs
        return wrench_sensor + self.ft_bias + self.ft_drift + (0.0 + p.ft_noise_frac * self._normals(6)) * self.ft_fs

    def read(
        self, q: np.ndarray, dp: np.ndarray, wrench_sensor: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`encoders`, :meth:`pressures` and :meth:`force_torque` of one tick in one compiled call.

        Args:
            q: (6,) joint angles, rad.  dp: (n,) true Δp, Pa.  wrench_sensor: (6,) true sensor-frame wrench.
            dt: tick period, s.

        Returns:
            fresh (q (6,), dp (n,), ft (6,)) readings, identical to calling the three methods in that order.
        """
        from fdn_env.kernels import sensor_readings

        p = self.params
        n = dp.shape[0]
        line_c = self._ensure_line(dp, dt)
        z = self._normals(n + 12)
        q_out = np.empty(q.shape[0])
        dp_out = np.empty(n)
        ft_out = np.empty(6)
        wt = 2.0 * math.pi * p.ripple_hz * (self._tick * dt)
        self._tick += 1
        sensor_readings(q, self.encoder_offset, self.encoder_res, dp, self.dp_offset, p.dp_noise_std, p.dp_lsb,
                        wrench_sensor, self.ft_bias, self.ft_drift, self.ft_fs,
                        p.ft_drift_frac_per_sqrt_s * math.sqrt(dt), p.ft_noise_frac, z, q_out, dp_out, ft_out,
                        line_c, self.line_state, p.ripple_pa, wt, self.ripple_phase)
        return q_out, dp_out, ft_out
