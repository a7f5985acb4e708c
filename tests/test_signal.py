"""Tests for estimator.signal: FPF filters, causal denoising/derivatives, streaming features, sync, episode pipeline."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft
import scipy.signal

from estimator.episodes import Episode, EpisodeFormatError
from estimator.signal import (
    CausalInputFilter,
    bandpass,
    butterworth_magnitude,
    causal_butterworth,
    causal_savgol_derivatives,
    decompose,
    denoise_wrench,
    estimate_u_offset,
    fpf_response,
    input_denoise_sos,
    lowpass,
    prepare_episode,
    preprocess_episode,
    remove_static_offset,
    static_offset,
    wrench_sensor_to_base,
    zero_order_hold,
)
from estimator.testing import synthetic_episode

FS = 100.0


# ------------------------------------------------------------------------------------------------ response


def test_butterworth_magnitude_equals_formula() -> None:
    f = np.linspace(0.0, 50.0, 1001)
    for fc, r in [(1.0, 8), (15.0, 8), (2.5, 4)]:
        expected = 1.0 / np.sqrt(1.0 + (f / fc) ** (2 * r))
        np.testing.assert_allclose(butterworth_magnitude(f, fc, r), expected, rtol=1e-15, atol=0)
        assert butterworth_magnitude(fc, fc, r) == pytest.approx(1 / np.sqrt(2), abs=1e-15)
    assert butterworth_magnitude(-2.0, 1.0) == butterworth_magnitude(2.0, 1.0)
    with np.errstate(over="raise"):
        assert butterworth_magnitude(1e30, 1.0) == 0.0  # overflow to inf handled: H -> 0


def test_fpf_response_grid_and_reference_values() -> None:
    # authors' 200-point grid for T = 100 (digest §1.4)
    low, pad = fpf_response(100, FS, "low", 1.0)
    assert pad == 50 and low.shape == (101,)
    freqs = scipy.fft.rfftfreq(200, 1 / FS)
    np.testing.assert_allclose(low, butterworth_magnitude(freqs, 1.0, 8))
    band, _ = fpf_response(100, FS, "band", 1.0, 15.0)
    ref = {1.0: 0.2929, 1.5: 0.9610, 5.0: 1.0000, 10.0: 0.9992, 14.5: 0.7952, 15.0: 0.7071, 20.0: 0.0996, 30.0: 0.0039}
    for f, value in ref.items():
        assert band[int(round(f / 0.5))] == pytest.approx(value, abs=1e-4)
    high, _ = fpf_response(100, FS, "high", 1.0)
    np.testing.assert_allclose(high, 1.0 - low)
    assert not low.flags.writeable
    odd, pad_odd = fpf_response(7, FS, "low", 1.0)
    assert pad_odd == 3 and odd.shape == (13 // 2 + 1,)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_samples=0, fs_hz=FS, kind="low", cutoff_hz=1.0),
        dict(n_samples=10, fs_hz=0.0, kind="low", cutoff_hz=1.0),
        dict(n_samples=10, fs_hz=FS, kind="low", cutoff_hz=-1.0),
        dict(n_samples=10, fs_hz=FS, kind="band", cutoff_hz=1.0, high_hz=0.5),
        dict(n_samples=10, fs_hz=FS, kind="band", cutoff_hz=1.0),
        dict(n_samples=10, fs_hz=FS, kind="notch", cutoff_hz=1.0),
    ],
)
def test_fpf_response_rejects_bad_arguments(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        fpf_response(**kwargs)


# ------------------------------------------------------------------------------------------------ FFT filters


def test_lowpass_is_reflect_pad_fft_mask_crop() -> None:
    rng = np.random.default_rng(0)
    for n in (100, 101, 2, 1):
        x = rng.normal(size=(n, 3))
        pad = n // 2
        padded = np.pad(x, ((pad, pad), (0, 0)), mode="reflect") if pad else x
        spec = np.fft.rfft(padded, axis=0) * butterworth_magnitude(np.fft.rfftfreq(len(padded), 1 / FS), 1.0)[:, None]
        expected = np.fft.irfft(spec, n=len(padded), axis=0)[pad : pad + n]
        np.testing.assert_allclose(lowpass(x, 1.0, FS), expected, atol=1e-12)


def _tone_gain(y: np.ndarray, x: np.ndarray, margin: int) -> float:
    core = slice(margin, len(x) - margin)
    return float(np.sqrt(np.mean(y[core] ** 2) / np.mean(x[core] ** 2)))


@pytest.mark.parametrize("freq", [0.3, 1.0, 1.5, 5.0])
def test_sinusoids_pass_or_stop_as_the_response_says(freq: float) -> None:
    t = np.arange(6000) / FS  # 60 s: integer number of periods for every tested frequency
    x = np.sin(2 * np.pi * freq * t)
    margin = 1000
    low_gain = _tone_gain(lowpass(x, 1.0, FS), x, margin)
    assert low_gain == pytest.approx(float(butterworth_magnitude(freq, 1.0)), abs=2e-3)
    band_gain = _tone_gain(bandpass(x, 1.0, 15.0, FS), x, margin)
    expected_band = float((1 - butterworth_magnitude(freq, 1.0)) * butterworth_magnitude(freq, 15.0))
    assert band_gain == pytest.approx(expected_band, abs=2e-3)
    if freq == 0.3:
        assert low_gain > 0.999 and band_gain < 2e-3  # the trend band passes the 1 Hz low-pass only
    if freq == 5.0:
        assert low_gain < 1e-3 and band_gain > 0.999


def test_decompose_is_exact_and_axis_aware() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(4, 500, 6)) * 100
    trend, residual = decompose(x, 1.0, FS, axis=1)
    np.testing.assert_allclose(trend + residual, x, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(residual, x - trend)
    np.testing.assert_allclose(trend[2], lowpass(x[2], 1.0, FS, axis=0), atol=1e-12)
    np.testing.assert_allclose(trend, np.moveaxis(lowpass(np.moveaxis(x, 1, 0), 1.0, FS), 0, 1), atol=1e-12)


def test_lowpass_keeps_constants_and_rejects_empty_input() -> None:
    np.testing.assert_allclose(lowpass(np.full((50, 2), 3.5), 1.0, FS), 3.5, atol=1e-12)
    with pytest.raises(ValueError, match="no samples"):
        lowpass(np.zeros((0, 3)), 1.0, FS)
    with pytest.raises(TypeError):
        lowpass(np.array(["a", "b"]), 1.0, FS)


def test_denoise_wrench_is_15hz_order8_lowpass() -> None:
    x = np.random.default_rng(2).normal(size=(1000, 6))
    np.testing.assert_array_equal(denoise_wrench(x), lowpass(x, 15.0, FS, order=8))


# ------------------------------------------------------------------------------------------------ causal filters


def test_causal_butterworth_matches_scipy_and_reference_step() -> None:
    sos = input_denoise_sos()
    np.testing.assert_allclose(sos, scipy.signal.butter(4, 15, fs=100, output="sos"))
    step = causal_butterworth(np.ones(5))
    np.testing.assert_allclose(step, [0.019, 0.122, 0.372, 0.716, 1.005], atol=1.5e-3)  # digest §4.2
    x = np.random.default_rng(3).normal(size=(300, 2))
    np.testing.assert_array_equal(causal_butterworth(x), scipy.signal.sosfilt(sos, x, axis=0))


def test_savgol_derivatives_exact_on_cubics_after_warmup() -> None:
    t = np.arange(400) / FS
    a, b, c, d = 0.3, -1.2, 0.7, 0.25
    q = np.stack([a + b * t + c * t**2 + d * t**3, 2.0 - 0.5 * t**2], axis=1)
    qdot, qddot = causal_savgol_derivatives(q, FS)
    warm = slice(30, None)
    np.testing.assert_allclose(qdot[warm, 0], (b + 2 * c * t + 3 * d * t**2)[warm], rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(qddot[warm, 0], (2 * c + 6 * d * t)[warm], rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(qdot[warm, 1], (-t)[warm], atol=1e-9)
    np.testing.assert_allclose(qddot[warm, 1], -1.0, atol=1e-7)
    # replicate padding: a ramp starting at k = 0 has zero derivatives at k = 0, and a bias before warm-up
    ramp_dot, ramp_ddot = causal_savgol_derivatives(t, FS)
    assert ramp_dot[0] == pytest.approx(0.0, abs=1e-9) and ramp_ddot[0] == pytest.approx(0.0, abs=1e-6)
    assert abs(ramp_dot[10] - 1.0) > 1e-3


def test_savgol_derivatives_are_strictly_causal() -> None:
    rng = np.random.default_rng(4)
    q = rng.normal(size=(200, 3))
    qdot, qddot = causal_savgol_derivatives(q, FS)
    for k in (0, 1, 57, 199):
        changed = q.copy()
        changed[k:] += rng.normal(size=changed[k:].shape)
        cdot, cddot = causal_savgol_derivatives(changed, FS)
        np.testing.assert_array_equal(cdot[:k], qdot[:k])
        np.testing.assert_array_equal(cddot[:k], qddot[:k])
        assert not np.array_equal(cdot[k], qdot[k])


# ------------------------------------------------------------------------------------------------ streaming features


def _streams(seed: int, b: int = 3, m: int = 250, n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1, 1, (b, 1, n)) + np.cumsum(rng.normal(0, 1e-3, (b, m, n)), axis=1)
    u = 1e5 * rng.normal(size=(b, m, n)) + 3e4
    return q, u


def test_streaming_block_equals_sample_by_sample_and_random_chunks() -> None:
    q, u = _streams(5)
    offset = np.full(6, 3e4)
    block = CausalInputFilter(3, 6, u_offset=offset).update(q, u)
    single = CausalInputFilter(3, 6, u_offset=offset)
    per_sample = np.stack([single.update(q[:, k], u[:, k]) for k in range(q.shape[1])], axis=1)
    np.testing.assert_array_equal(per_sample, block)
    chunked = CausalInputFilter(3, 6, u_offset=offset)
    edges = [0, 1, 2, 33, 34, 120, 250]
    parts = [chunked.update(q[:, a:b], u[:, a:b]) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    np.testing.assert_array_equal(np.concatenate(parts, axis=1), block)
    assert single.warm.all() and (single.n_seen == 250).all()


def test_streaming_features_match_offline_functions() -> None:
    q, u = _streams(6, b=2)
    offset = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) * 1e4
    feats = CausalInputFilter(2, 6, u_offset=offset).update(q, u)
    n = 6
    for s in range(2):
        dq_f = causal_butterworth(q[s] - q[s, 0])
        qdot, qddot = causal_savgol_derivatives(dq_f, FS)
        np.testing.assert_allclose(feats[s, :, :n], dq_f, atol=1e-15)
        np.testing.assert_allclose(feats[s, :, n : 2 * n], qdot, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(feats[s, :, 2 * n : 3 * n], qddot, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(feats[s, :, 3 * n : 4 * n], causal_butterworth(u[s] - offset), rtol=1e-12)
        np.testing.assert_array_equal(feats[s, :, 4 * n :], np.broadcast_to(q[s, 0], (q.shape[1], n)))


def test_streaming_reset_of_one_stream() -> None:
    q, u = _streams(7, b=2)
    filt = CausalInputFilter(2, 6)
    filt.update(q[:, :100], u[:, :100])
    filt.reset(streams=[1])
    assert list(filt.n_seen) == [100, 0]
    out = filt.update(q[:, 100:], u[:, 100:])
    # stream 0 continues its history, stream 1 restarts as a fresh filter on the new data
    np.testing.assert_array_equal(out[0], CausalInputFilter(2, 6).update(q, u)[0, 100:])
    np.testing.assert_array_equal(out[1], CausalInputFilter(1, 6).update(q[1:, 100:], u[1:, 100:])[0])


def test_streaming_rejects_bad_input_without_corrupting_state() -> None:
    q, u = _streams(8, b=2, m=20)
    filt = CausalInputFilter(2, 6)
    filt.update(q[:, :10], u[:, :10])
    bad = q[:, 10].copy()
    bad[0, 2] = np.nan
    with pytest.raises(ValueError, match="non-finite values in q"):
        filt.update(bad, u[:, 10])
    with pytest.raises(ValueError, match="shape"):
        filt.update(q[:1, 10], u[:1, 10])
    with pytest.raises(ValueError, match="u_offset"):
        CausalInputFilter(2, 6, u_offset=np.zeros(5))
    rest = filt.update(q[:, 10:], u[:, 10:])
    np.testing.assert_array_equal(rest, CausalInputFilter(2, 6).update(q, u)[:, 10:])


# ------------------------------------------------------------------------------------------------ sync, offsets, frames


def test_zero_order_hold() -> None:
    t_src = np.array([0.0, 1.0, 2.0])
    x_src = np.array([[10.0], [20.0], [30.0]])
    out = zero_order_hold(t_src, x_src, np.array([0.0, 0.5, 1.0, 1.999, 2.0, 7.0]))
    np.testing.assert_array_equal(out[:, 0], [10, 10, 20, 20, 30, 30])
    with pytest.raises(ValueError, match="before the first source stamp"):
        zero_order_hold(t_src, x_src, np.array([-0.1, 0.5]))
    np.testing.assert_array_equal(zero_order_hold(t_src, x_src, np.array([-0.1]), before="first"), [[10.0]])
    assert np.isnan(zero_order_hold(t_src, x_src, np.array([-0.1]), before="nan")[0, 0])
    with pytest.raises(ValueError, match="strictly increasing"):
        zero_order_hold(np.array([0.0, 0.0]), x_src[:2], np.array([0.0]))


def test_static_offset_removal_and_u_offset() -> None:
    t = 5.0 + np.arange(1000) / FS  # window is relative to t[0]
    x = np.column_stack([np.full(1000, 2.0), np.where(t - t[0] < 3.0, -1.0, 4.0)])
    assert static_offset(x, t, [0.0, 2.0]) == pytest.approx([2.0, -1.0])
    np.testing.assert_allclose(remove_static_offset(x, t, [0.0, 2.0])[:, 0], 0.0)
    np.testing.assert_allclose(estimate_u_offset(x, t, 3.0), [2.0, (300 * -1.0 + 4.0) / 301])
    with pytest.raises(ValueError, match="no samples"):
        static_offset(x, t, [20.0, 30.0])


def test_wrench_sensor_to_base_rotates_force_and_moment() -> None:
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    w = np.array([[1.0, 0.0, 2.0, 0.0, 3.0, 0.0]])
    np.testing.assert_allclose(wrench_sensor_to_base(w, rz), [[0.0, 1.0, 2.0, -3.0, 0.0, 0.0]])
    per_sample = np.stack([rz, np.eye(3)])
    out = wrench_sensor_to_base(np.repeat(w, 2, axis=0), per_sample)
    np.testing.assert_allclose(out[1], w[0])
    with pytest.raises(ValueError, match="rotation"):
        wrench_sensor_to_base(w, np.eye(2))


# ------------------------------------------------------------------------------------------------ episode pipeline


def _rotated_copy(ep: Episode, angle: float) -> Episode:
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    raw = ep.wrench_raw.copy()
    raw[:, :3] = raw[:, :3] @ rot  # = (R^T f)^T, the sensor-frame reading of a base-frame force
    raw[:, 3:] = raw[:, 3:] @ rot
    return Episode(
        ep.t,
        ep.q,
        ep.u,
        raw,
        np.broadcast_to(rot, (ep.n_samples, 3, 3)).copy(),
        ep.sensor_position,
        dict(ep.metadata),
        dict(ep.extras),
    )


def test_prepare_episode_pipeline() -> None:
    ep = synthetic_episode(1500, seed=3)
    x, wrench = prepare_episode(ep)
    assert x.shape == (1500, 30) and wrench.shape == (1500, 6) and x.dtype == np.float64
    t = ep.t
    base = ep.wrench_raw  # identity sensor rotation in the synthetic episode
    expected = lowpass(base - static_offset(base, t, ep.metadata["static_window_s"]), 15.0, FS)
    np.testing.assert_allclose(wrench, expected, atol=1e-9)
    u_off = estimate_u_offset(ep.u, t, 3.0)
    np.testing.assert_allclose(x[:, 18:24], causal_butterworth(ep.u - u_off), rtol=1e-12, atol=1e-6)
    np.testing.assert_array_equal(x[:, 24:], np.broadcast_to(ep.q[0], (1500, 6)))
    assert np.all(x[0, :6] == 0.0)
    # the frame transform undoes a rotated sensor
    _, rotated = prepare_episode(_rotated_copy(ep, 0.7))
    np.testing.assert_allclose(rotated, wrench, atol=1e-8)
    x32, w32 = prepare_episode(ep, dtype=np.float32)
    assert x32.dtype == np.float32 and w32.dtype == np.float32


def test_prepare_episode_equals_online_streaming() -> None:
    ep = synthetic_episode(600, seed=4)
    prepared = preprocess_episode(ep)
    online = CausalInputFilter(1, 6, u_offset=prepared.u_offset)
    stream = np.stack([online.update(ep.q[k][None], ep.u[k][None])[0] for k in range(ep.n_samples)])
    np.testing.assert_array_equal(stream, prepared.x)
    given = preprocess_episode(ep, u_offset=np.zeros(6))
    np.testing.assert_allclose(given.x[:, 18:24], causal_butterworth(ep.u), rtol=1e-12)
    assert np.allclose(prepared.wrench_offset, static_offset(ep.wrench_raw, ep.t, ep.metadata["static_window_s"]))


def test_prepare_episode_errors_name_episode_and_field() -> None:
    ep = synthetic_episode(500, seed=5, name="ep_bad")
    bad_window = Episode(
        ep.t,
        ep.q,
        ep.u,
        ep.wrench_raw,
        ep.sensor_rotation,
        ep.sensor_position,
        {**ep.metadata, "static_window_s": [50.0, 60.0]},
        ep.extras,
    )
    with pytest.raises(EpisodeFormatError, match=r"ep_bad.*static_window_s"):
        prepare_episode(bad_window)
    q = ep.q.copy()
    q[10, 1] = np.nan
    with pytest.raises(EpisodeFormatError, match=r"ep_bad.*'q'"):
        prepare_episode(
            Episode(ep.t, q, ep.u, ep.wrench_raw, ep.sensor_rotation, ep.sensor_position, ep.metadata, ep.extras)
        )
    wrong_rate = Episode(
        ep.t * 2, ep.q, ep.u, ep.wrench_raw, ep.sensor_rotation, ep.sensor_position, ep.metadata, ep.extras
    )
    with pytest.raises(ValueError, match=r"ep_bad.*field 't'"):
        prepare_episode(wrong_rate)
    with pytest.raises(ValueError, match=r"ep_bad.*u_offset"):
        prepare_episode(ep, u_offset=np.zeros(3))
    # without offset removal the static window is not needed
    x, _ = prepare_episode(bad_window, remove_wrench_offset=False)
    assert x.shape == (500, 30)
