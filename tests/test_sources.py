"""estimator.sources: the wrench-source protocol, FDN/sensor/delayed/none sources, the guard, the registry."""

from __future__ import annotations

import copy
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from numpy.lib.stride_tricks import sliding_window_view

import estimator
from estimator import weights
from estimator.online import StreamingEstimator
from estimator.signal import preprocess_episode, remove_static_offset, wrench_sensor_to_base
from estimator.sources import (
    PRIOR_STD,
    DelayedSensorSource,
    FDNSource,
    GuardedSource,
    NoneSource,
    SensorSource,
    WrenchEstimate,
    WrenchSource,
    make_source,
    register_source,
    source_names,
    supports_stream_ids,
)
from estimator.testing import synthetic_episode, tiny_fdn_checkpoint

N = 420


@pytest.fixture(scope="module")
def forecaster(tmp_path_factory: pytest.TempPathFactory):
    torch.set_num_threads(1)
    return estimator.load(tiny_fdn_checkpoint(tmp_path_factory.mktemp("tiny"), steps=10))


@pytest.fixture(scope="module")
def episodes():
    return [synthetic_episode(N, seed=s, session="soft" if s % 2 else "stiff") for s in (11, 12, 13)]


def _feed(source, episode, rows=None, measurement=True):
    rows = range(episode.n_samples) if rows is None else rows
    base = wrench_sensor_to_base(episode.wrench_raw, episode.sensor_rotation)
    return [source.update(episode.q[i][None], episode.u[i][None], base[i][None] if measurement else None)
            for i in rows]


def test_every_source_follows_the_protocol(forecaster) -> None:
    hs = (0.1, 0.5)
    for source in (FDNSource(forecaster, 2, hs), SensorSource(2, hs), DelayedSensorSource(2, hs), NoneSource(2, hs)):
        assert isinstance(source, WrenchSource)
        est = source.update(np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 6)))
        assert isinstance(est, WrenchEstimate)
        assert est.mean.shape == est.std.shape == (2, 2, 6) and est.valid.shape == est.warm.shape == (2,)
        assert est.mean.dtype == np.float64 and est.valid.dtype == bool
        assert np.isfinite(est.mean).all() and (est.std >= 0).all()


def test_fdn_source_estimates_u_offset_from_the_static_phase_like_offline(forecaster, episodes) -> None:
    ep = episodes[0]
    offline = preprocess_episode(ep)  # u_offset = mean of u over the first 3 s, as in training
    src = FDNSource(forecaster, horizons_s=(0.1, 0.5), static_s=3.0)
    out = _feed(src, ep, measurement=False)
    np.testing.assert_allclose(src.u_offset[0], offline.u_offset, rtol=1e-12)
    np.testing.assert_allclose(src.estimator.history()[0], offline.x[-100:], rtol=1e-7, atol=1e-4)
    windows = np.ascontiguousarray(sliding_window_view(offline.x, 100, axis=0).transpose(0, 2, 1))
    fc = forecaster.forecast(windows)  # window k ends at sample k + 99
    std_o = forecaster.norm_stats.std_o
    for i in (300, 350, N - 1):
        np.testing.assert_allclose(out[i].mean[0, 0] / std_o, fc.mean[i - 99, 9] / std_o, atol=1e-4)
        np.testing.assert_allclose(out[i].mean[0, 1] / std_o, fc.mean[i - 99, 49] / std_o, atol=1e-4)
    warm = [bool(o.warm[0]) for o in out]
    assert warm[:300] == [False] * 300 and all(warm[300:])  # offset window: samples 0..300 (t <= 3 s)
    assert [bool(o.valid[0]) for o in out] == warm
    np.testing.assert_allclose(out[50].mean[0, 0], forecaster.norm_stats.mean_o, rtol=1e-6)  # constant predictor


def test_fdn_source_with_a_known_offset_is_the_streaming_estimator(forecaster, episodes) -> None:
    ep = episodes[1]
    off = preprocess_episode(ep).u_offset
    src = FDNSource(forecaster, u_offset=off, refresh_period=5, stagger=True)
    ref = StreamingEstimator(forecaster, t_delay_s=0.1, refresh_period=5, stagger=True, u_offset=off)
    for i in range(250):
        a = src.update(ep.q[i][None], ep.u[i][None])
        b = ref.update(ep.q[i], ep.u[i])
        np.testing.assert_array_equal(a.mean[0, 0], b.mean)
        assert bool(a.warm[0]) == bool(b.warm)


def test_fdn_batched_streams_equal_single_streams_after_resets(forecaster, episodes) -> None:
    batched = FDNSource(forecaster, n_streams=3, static_s=1.0)
    singles = [FDNSource(forecaster, static_s=1.0) for _ in episodes]
    for i in range(N):
        if i == 200:  # stream 1 starts a new episode
            batched.reset([1])
            singles[1].reset()
        q = np.stack([e.q[i] for e in episodes])
        u = np.stack([e.u[i] for e in episodes])
        b = batched.update(q, u)
        for k, s in enumerate(singles):
            r = s.update(q[k][None], u[k][None])
            np.testing.assert_allclose(b.mean[k], r.mean[0], rtol=1e-6, atol=1e-6)
            assert b.warm[k] == r.warm[0] and b.valid[k] == r.valid[0]
    assert b.warm.tolist() == [True, True, True]
    assert not FDNSource(forecaster, n_streams=3, static_s=1.0).update(q, u).warm.any()


def test_fdn_source_never_returns_nan_and_flags_bad_input(forecaster, episodes) -> None:
    ep = episodes[2]
    src = FDNSource(forecaster, static_s=1.0)
    for i in range(N):
        q, u = ep.q[i].copy(), ep.u[i].copy()
        if i in (200, 201):
            q[1] = np.nan
        r = src.update(q[None], u[None])
        assert np.isfinite(r.mean).all() and np.isfinite(r.std).all()
        if i in (200, 201):
            assert not r.valid[0] and r.warm[0]
    assert r.valid[0]
    with pytest.raises(ValueError, match=r"q must have shape \(1, 6\)"):
        src.update(np.zeros((1, 5)), np.zeros((1, 6)))


def test_sensor_source_is_the_offset_free_base_frame_wrench(episodes) -> None:
    ep = episodes[0]
    base = wrench_sensor_to_base(ep.wrench_raw, ep.sensor_rotation)
    target = remove_static_offset(base, ep.t, (0.0, 3.0))
    out = _feed(SensorSource(horizons_s=(0.1, 1.0), static_s=3.0), ep)
    warm = np.array([bool(o.warm[0]) for o in out])
    assert not warm[:300].any() and warm[300:].all()
    got = np.array([o.mean[0] for o in out[300:]])  # (N-300, H, 6)
    np.testing.assert_allclose(got[:, 0], target[300:], atol=1e-9)
    np.testing.assert_array_equal(got[:, 0], got[:, 1])  # a zero-order hold for every horizon
    assert (out[-1].std == 0).all() and (out[10].std == PRIOR_STD).all() and (out[10].mean == 0).all()

    delayed = _feed(DelayedSensorSource(static_s=3.0), ep)
    assert DelayedSensorSource().delay_samples == 10
    d = np.array([o.mean[0, 0] for o in delayed[300:]])
    np.testing.assert_allclose(d, target[290:-10], atol=1e-9)


def test_sensor_noise_is_seeded_per_stream_and_missing_readings_are_flagged(episodes) -> None:
    ep = episodes[1]
    base = wrench_sensor_to_base(ep.wrench_raw, ep.sensor_rotation)

    def run(n_streams, seed, rows=350):
        src = SensorSource(n_streams, noise_std=2.0, static_s=1.0, seed=0)
        src.reset(seed=seed)
        return [src.update(None, None, np.repeat(base[i][None], n_streams, 0)) for i in range(rows)]

    a, b, c = run(2, 7), run(2, 7), run(3, 7)
    np.testing.assert_array_equal(a[-1].mean, b[-1].mean)
    np.testing.assert_array_equal(a[-1].mean[:2], c[-1].mean[:2])  # stream i's noise ignores the other streams
    assert not np.array_equal(a[-1].mean[0], a[-1].mean[1])
    assert (a[-1].std == 2.0).all()
    src = SensorSource(static_s=1.0)
    for i in range(150):
        r = src.update(None, None, base[i][None])
    r = src.update(None, None, None)
    assert not r.valid[0] and r.warm[0] and np.isfinite(r.mean).all()
    np.testing.assert_allclose(r.mean[0, 0], base[149] - base[:101].mean(axis=0))  # held last reading


def test_none_source() -> None:
    est = NoneSource(4, (0.1, 0.2)).update(None, None)
    assert not est.valid.any() and not est.warm.any()
    assert (est.mean == 0).all() and np.array_equal(est.std, np.broadcast_to(PRIOR_STD, (4, 2, 6)))


class _Broken:
    privileged = False

    def __init__(self, mode: str, n_streams: int = 2):
        self.mode, self.n_streams, self.horizons_s, self.calls = mode, n_streams, (0.1,), 0

    def reset(self, stream_ids=None, **kwargs):
        pass

    def update(self, q, u, measurement=None):
        self.calls += 1
        mean = np.full((self.n_streams, 1, 6), float(self.calls))
        std = np.ones((self.n_streams, 1, 6))
        if self.calls > 3:
            if self.mode == "raise":
                raise RuntimeError("model exploded")
            if self.mode == "nan":
                mean[1] = np.nan
            if self.mode == "shape":
                mean = mean[:, 0]
        flags = np.ones(self.n_streams, dtype=bool)
        return WrenchEstimate(mean, std, flags, flags)


@pytest.mark.parametrize("mode", ["raise", "nan", "shape"])
def test_a_failing_source_never_reaches_the_caller_as_nan(mode: str) -> None:
    guarded = GuardedSource(_Broken(mode), std_inflation=3.0)
    for _ in range(3):
        est = guarded.update(np.zeros((2, 6)), np.zeros((2, 6)))
    assert est.valid.all() and guarded.n_failures == 0
    with pytest.warns(RuntimeWarning, match="_Broken failed"):
        est = guarded.update(np.zeros((2, 6)), np.zeros((2, 6)))
    est2 = guarded.update(np.zeros((2, 6)), np.zeros((2, 6)))  # warned once, counted
    assert guarded.n_failures == 2 and guarded.last_error
    for e in (est, est2):
        assert np.isfinite(e.mean).all() and np.isfinite(e.std).all()
        bad = [1] if mode == "nan" else [0, 1]
        assert not e.valid[bad].any()
        np.testing.assert_array_equal(e.mean[bad], 3.0)  # held: the last good mean
        np.testing.assert_array_equal(e.std[bad], 3.0)  # with the std inflated
    guarded.reset()
    est = guarded.update(np.zeros((2, 6)), np.zeros((2, 6)))
    if mode != "nan":
        assert (est.mean == 0).all() and np.array_equal(est.std[0, 0], PRIOR_STD)  # no good value since reset


def test_registry() -> None:
    assert {"fdn", "sensor", "delayed", "none"} <= set(source_names())
    assert isinstance(make_source("delayed", n_streams=2), DelayedSensorSource)
    assert make_source("none", n_streams=3, horizons_s=(0.1, 0.2), static_s=3.0).update(None, None).mean.shape == (
        3, 2, 6)
    with pytest.raises(KeyError, match="unknown wrench source 'kalman'"):
        make_source("kalman")
    register_source("test_zero", lambda **kw: NoneSource(**kw))
    assert isinstance(make_source("test_zero", n_streams=2), NoneSource)
    with pytest.raises(ValueError, match="already registered"):
        register_source("test_zero", NoneSource)
    register_source("test_zero", SensorSource, overwrite=True)
    assert isinstance(make_source("test_zero"), SensorSource)


def test_default_checkpoint_name_resolves_to_package_data(monkeypatch, tmp_path: Path, forecaster) -> None:
    assert weights.DEFAULT_CHECKPOINT_DIR == Path(weights.__file__).parent / "default"
    monkeypatch.setitem(weights.CHECKPOINT_NAMES, "default", tmp_path / "absent")
    with pytest.raises(FileNotFoundError, match="shipped 'default' checkpoint is not installed"):
        FDNSource("default")
    assert weights.resolve_checkpoint(str(tmp_path)) == tmp_path


@pytest.mark.parametrize("name", ["fdn", "sensor"])
def test_sources_survive_pickle_and_deepcopy_mid_stream(name: str, forecaster, episodes) -> None:
    ep = episodes[0]
    kw = {"forecaster": forecaster, "static_s": 1.0} if name == "fdn" else {"noise_std": 1.0, "seed": 3}
    src = make_source(name, **kw)
    _feed(src, ep, range(150))
    clones = [pickle.loads(pickle.dumps(src)), copy.deepcopy(src)]
    ref = _feed(src, ep, range(150, 220))
    for clone in clones:
        got = _feed(clone, ep, range(150, 220))
        np.testing.assert_array_equal(got[-1].mean, ref[-1].mean)
        assert got[-1].valid[0] == ref[-1].valid[0]


@pytest.mark.parametrize("name", ["fdn", "sensor"])
def test_masked_update_feeds_only_the_selected_streams(name: str, forecaster, episodes) -> None:
    kw = {"forecaster": forecaster, "static_s": 1.0} if name == "fdn" else {"noise_std": 1.0, "seed": 5,
                                                                            "static_s": 1.0}
    both = make_source(name, n_streams=2, **kw)
    single = make_source(name, n_streams=1, **(kw | ({"seed": 6} if name == "sensor" else {})))
    ep, lag = episodes[0], 23
    base = wrench_sensor_to_base(ep.wrench_raw, ep.sensor_rotation)
    r = None
    for i in range(N):
        j = max(i - lag, 0)
        q, u, m = np.stack([ep.q[i], ep.q[j]]), np.stack([ep.u[i], ep.u[j]]), np.stack([base[i], base[j]])
        prev = r
        r = both.update(q, u, m, stream_ids=None if i >= lag else [0])
        if i < lag and prev is not None:
            np.testing.assert_array_equal(r.mean[1], prev.mean[1])  # not fed: its last estimate
        if i >= lag:
            s1 = single.update(q[1:], u[1:], m[1:])
            np.testing.assert_allclose(r.mean[1], s1.mean[0], rtol=1e-6, atol=1e-5)
            assert r.valid[1] == s1.valid[0] and r.warm[1] == s1.warm[0]
    assert r.valid.all()


def test_guard_without_stream_ids_support_gives_the_cold_fallback() -> None:
    inner = _Broken("none")
    assert not supports_stream_ids(inner) and supports_stream_ids(SensorSource())
    guarded = GuardedSource(inner)
    guarded.update(np.zeros((2, 6)), np.zeros((2, 6)))
    est = guarded.update(np.zeros((2, 6)), np.zeros((2, 6)), stream_ids=[1])
    assert inner.calls == 1  # the source was not called
    assert est.valid.tolist() == [True, False] and (est.mean[0] == 1.0).all() and (est.mean[1] == 0).all()
    np.testing.assert_array_equal(est.std[1, 0], PRIOR_STD)
