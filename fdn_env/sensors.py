"""100 Hz sensor models: anti-alias decimation from the physics rate, encoder, Δp transducer and F/T imperfections.

All randomness comes from the ``numpy.random.Generator`` handed in, so a seed fixes every reading.

* Decimation (the logger): a causal elliptic IIR low-pass designed with :func:`scipy.signal.iirdesign` at the
  physics rate (pass band to ``passband_hz`` = 35 Hz within 0.5 dB, ≥ ``stop_db`` = 45 dB from ``stopband_hz``
  = 50 Hz, i.e. above the 100 Hz logger's Nyquist frequency), run on every physics step and sampled once per
  control tick (:class:`Decimator`); its response is defined in Hz, so a smaller physics step changes nothing
  but the accuracy of the discretisation.
* Encoders: offset (per episode) + quantisation to ``counts_per_rev``.
* Δp transducers sit at the joints (as in the paper): each sees its actuator's chamber Δp through its own
  bandwidth (first order, ``dp_bandwidth_hz``; industrial strain-gauge/thin-film pressure transmitters respond in
  ≈0.5–2 ms), then the logger adds the transducer's offset and white noise and quantises (16 bit over 0–40 MPa).
* F/T (HBK MCS10, BG2-025 class full scale 5 kN / 350 Nm): per-episode bias, slow random-walk drift, white noise,
  in the sensor frame.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["SensorParams", "SensorSuite", "Decimator", "decimation_filter"]


@dataclass(frozen=True)
class SensorParams:
    """Sensor imperfections (SI). ``*_fs`` are full scales used to size bias/noise.

    Attributes:
        counts_per_rev: encoder resolution.  encoder_offset_std: per-episode encoder offset std, rad.
        dp_offset_std: Δp transducer zero offset std, Pa.  dp_noise_std: Δp white noise std, Pa.
        dp_lsb: logger quantisation step of Δp, Pa.  dp_bandwidth_hz: Δp transducer bandwidth (first order), Hz.
        ft_force_fs, ft_moment_fs: F/T full scales, N and Nm.  ft_bias_frac: bias as a fraction of full scale.
        ft_noise_frac: white noise std as a fraction of full scale.  ft_drift_frac_per_sqrt_s: random-walk drift.
        hold_displacement: nominal displacement [m³/rad] that turns a held joint's servo torque into a "Δp".
    """

    counts_per_rev: int = 2**20
    encoder_offset_std: float = math.radians(0.02)
    dp_offset_std: float = 0.03e6
    dp_noise_std: float = 0.012e6
    dp_lsb: float = 40.0e6 / 2**16
    dp_bandwidth_hz: float = 300.0
    ft_force_fs: float = 5000.0
    ft_moment_fs: float = 350.0
    ft_bias_frac: float = 0.003
    ft_noise_frac: float = 0.0003
    ft_drift_frac_per_sqrt_s: float = 0.00001
    hold_displacement: float = 1.5e-5

    def as_dict(self) -> dict:
        """JSON-serialisable parameters."""
        return asdict(self)


def decimation_filter(physics_hz: float, passband_hz: float = 35.0, stopband_hz: float = 50.0,
                      stop_db: float = 45.0, ripple_db: float = 0.5) -> np.ndarray:
    """Second-order sections (n, 6) of the logger's anti-alias low-pass at sampling rate ``physics_hz`` [Hz].

    An elliptic IIR from :func:`scipy.signal.iirdesign`: gain within ``ripple_db`` up to ``passband_hz`` and at
    least ``stop_db`` of attenuation from ``stopband_hz`` on (both in Hz, so the response does not depend on the
    physics step). Raises ``ValueError`` when the bands do not fit below the Nyquist frequency.
    """
    from scipy.signal import iirdesign

    if not 0 < passband_hz < stopband_hz < 0.5 * physics_hz:
        raise ValueError(f"decimation_filter: need 0 < passband ({passband_hz}) < stopband ({stopband_hz}) < "
                         f"Nyquist ({0.5 * physics_hz}) Hz")
    return np.ascontiguousarray(iirdesign(passband_hz, stopband_hz, ripple_db, stop_db, ftype="ellip",
                                          output="sos", fs=physics_hz), dtype=np.float64)


class Decimator:
    """Anti-alias filter state of ``n_channels`` signals at the physics rate (sampled once per control tick).

    ``sos`` (n_sec, 6) from :func:`decimation_filter`; ``state`` (n_channels, n_sec, 2) is advanced by the tick
    kernel on every physics step (:func:`fdn_env.kernels.substep_post`).
    """

    def __init__(self, n_channels: int, physics_hz: float):
        self.sos = decimation_filter(physics_hz)
        self.state = np.zeros((int(n_channels), self.sos.shape[0], 2))

    def settle(self, values: np.ndarray) -> None:
        """Put every channel in steady state at ``values`` (n_channels,): the filter's DC state (a settled logger)."""
        from scipy.signal import sosfilt_zi

        zi = sosfilt_zi(self.sos)  # (n_sec, 2) steady state for a unit input
        self.state[:] = zi[None, :, :] * np.asarray(values, dtype=float)[:, None, None]


class SensorSuite:
    """Per-episode sensor imperfections; call :meth:`read` once per 100 Hz tick.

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

    def dp_noise_rms(self) -> float:
        """Broadband Δp reading noise, Pa rms: white + quantisation (offset excluded)."""
        p = self.params
        return math.sqrt(p.dp_noise_std**2 + p.dp_lsb**2 / 12.0)

    def read(
        self, q: np.ndarray, dp: np.ndarray, wrench_sensor: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Encoder, Δp and F/T readings of one tick in one compiled call (:func:`fdn_env.kernels.sensor_readings`).

        Args:
            q: (6,) joint angles, rad.  dp: (n,) anti-aliased transducer Δp, Pa.  wrench_sensor: (6,) anti-aliased
            sensor-frame wrench (N, Nm).  dt: tick period, s.

        Returns:
            fresh (q (6,), dp (n,), ft (6,)) readings.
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
