"""100 Hz sensor models: anti-alias decimation from the physics rate, encoder, Δp transducer and F/T imperfections.

All randomness comes from the ``numpy.random.Generator`` handed in, so a seed fixes every reading.

* Decimation: a causal windowed-sinc FIR (``n_taps`` over the last two control ticks, cut-off ``cutoff_hz``)
  applied to the 1 kHz signals, sampled once per tick (:class:`Decimator`).
* Encoders: offset (per episode) + quantisation to ``counts_per_rev``.
* Δp transducers: offset + white noise + quantisation (16 bit over 0–40 MPa).
* F/T (HBK MCS10, BG2-025 class full scale 5 kN / 350 Nm): per-episode bias, slow random-walk drift, white noise,
  in the sensor frame.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["SensorParams", "SensorSuite", "Decimator", "fir_taps"]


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

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return asdict(self)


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
        self._z = np.empty(0)
        self._zi = 0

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

    def pressures(self, dp: np.ndarray) -> np.ndarray:
        """Δp transducer reading (6,) Pa of true differential pressures ``dp`` (6,) Pa."""
        p = self.params
        noisy = dp + self.dp_offset + (0.0 + p.dp_noise_std * self._normals(dp.shape[0]))
        return np.round(noisy / p.dp_lsb) * p.dp_lsb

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
        z = self._normals(n + 12)
        q_out = np.empty(q.shape[0])
        dp_out = np.empty(n)
        ft_out = np.empty(6)
        sensor_readings(q, self.encoder_offset, self.encoder_res, dp, self.dp_offset, p.dp_noise_std, p.dp_lsb,
                        wrench_sensor, self.ft_bias, self.ft_drift, self.ft_fs,
                        p.ft_drift_frac_per_sqrt_s * math.sqrt(dt), p.ft_noise_frac, z, q_out, dp_out, ft_out)
        return q_out, dp_out, ft_out
