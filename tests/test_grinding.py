"""Tests of the height-map grinding model (fdn_env.grinding)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fdn_env.grinding import GrindingModel, MaterialParams, ToolParams, strength_field

TOP = 0.12
R = 0.075


def _model(seed=0, precut=None, material=None, tool=None):
    g = GrindingModel(0.6, 0.5, TOP, 0.1)
    g.reset(material or MaterialParams(chip_rate=0.0), tool or ToolParams(), seed=seed, precut=precut)
    return g


def _traverse(g, depth, feed, seconds, x0=1.0, h=1e-3):
    cz = TOP - depth + R
    forces = []
    for k in range(int(seconds / h)):
        forces.append(g.step(x0 - feed * k * h, 0.0, cz, h))
    return np.array(forces)


def test_no_force_and_no_removal_above_the_surface():
    g = _model()
    f = np.array([g.step(1.0 - 1e-3 * k * 1e-3, 0.0, TOP + R + 0.002, 1e-3) for k in range(2000)])
    assert np.all(f == 0.0)
    assert g.removed_volume == 0.0
    assert g.surface_clearance(1.0, TOP + R + 0.002) == pytest.approx(0.002 - (max(g.tooth_radius) - R), abs=1e-4)


def test_material_removal_rate_matches_geometry():
    depth, feed, seconds = 0.013, 1.5e-3, 12.0
    g = _model(precut=(1.08, 1.0, TOP - depth + R))
    v0 = g.removed_volume
    _traverse(g, depth, feed, seconds)
    removed = g.removed_volume - v0
    expected = ToolParams().width * depth * feed * (seconds - 0.3)  # the tooth path lags the pose by ~0.3 s
    assert removed == pytest.approx(expected, rel=0.15)
    hm = g.height_map()
    assert hm.shape[0] == g.nx and hm.min() == pytest.approx(TOP - depth, abs=2e-4)


def test_cutting_force_directions_and_session_scaling():
    depth = 0.013
    forces = {}
    for name, scale in (("soft", 1.0), ("stiff", 3.0)):
        g = _model(precut=(1.08, 1.0, TOP - depth + R), material=MaterialParams(strength_scale=scale, chip_rate=0.0))
        f = _traverse(g, depth, 1.5e-3 if name == "soft" else 0.45e-3, 8.0)[2000:]
        forces[name] = f
        assert f[:, 0].mean() > 5.0  # the block resists the -x feed: +x force on the tool
        assert f[:, 4].mean() < 0.0  # cutting torque opposes the +y drum rotation
        assert f[:, 2].mean() > 0.0  # radial force pushes the drum up, out of the cut
    # random chip-fracture pulses: strong fluctuation about the mean
    fx = forces["soft"][:, 0]
    assert fx.std() > 0.3 * fx.mean()
    assert np.abs(forces["stiff"][:, 0]).max() > np.abs(forces["soft"][:, 0]).max()


def test_tooth_pass_frequency_dominates_the_spectrum():
    depth = 0.013
    g = _model(precut=(1.08, 1.0, TOP - depth + R), tool=ToolParams(n_teeth=4, runout=0.0, pitch_jitter=0.0),
               material=MaterialParams(chip_rate=0.0, pass_cov=0.0, field_cov=0.0))
    fx = _traverse(g, depth, 1.5e-3, 10.0)[2000:, 0]
    spec = np.abs(np.fft.rfft(fx - fx.mean())) ** 2
    freqs = np.fft.rfftfreq(fx.size, 1e-3)
    f_peak = freqs[np.argmax(spec)]
    assert f_peak == pytest.approx(4 * 100 / 60, rel=0.05)


def test_reset_restores_the_block_and_is_deterministic():
    depth = 0.013
    g = _model(seed=5, precut=(1.08, 1.0, TOP - depth + R))
    pristine = g.height_map()
    a = _traverse(g, depth, 1.5e-3, 3.0)
    assert not np.array_equal(g.height_map(), pristine)
    g.reset(MaterialParams(chip_rate=0.0), ToolParams(), seed=5, precut=(1.08, 1.0, TOP - depth + R))
    np.testing.assert_array_equal(g.height_map(), pristine)
    b = _traverse(g, depth, 1.5e-3, 3.0)
    np.testing.assert_array_equal(a, b)


def test_elastic_body_contact_pushes_out_of_uncut_material():
    g = _model(material=MaterialParams(chip_rate=0.0, engagement_tau_s=1e3))
    g.step(1.0, 0.0, TOP + R + 0.01, 1e-3)  # smoothed tooth pose stays high: only the body touches
    f = g.step(1.0, 0.0, TOP + R - 0.006, 1e-3)
    for _ in range(50):
        f = g.step(1.0, 0.0, TOP + R - 0.006, 1e-3)
    assert f[2] > 10.0


def test_strength_field_statistics():
    s = strength_field(20000, 0.5e-3, 0.02, 0.15, np.random.default_rng(0))
    assert s.mean() == pytest.approx(1.0, abs=0.05)
    assert s.std() / s.mean() == pytest.approx(0.15, rel=0.3)
    # correlated: neighbouring cells nearly equal, far cells independent
    assert np.corrcoef(s[:-1], s[1:])[0, 1] > 0.95
    assert abs(np.corrcoef(s[:-400], s[400:])[0, 1]) < 0.3
    with pytest.raises(ValueError):
        strength_field(10, 0.0, 0.02, 0.1, np.random.default_rng(0))


def test_chipping_increases_peak_force():
    depth = 0.013
    base = MaterialParams(chip_rate=0.0, pass_cov=0.0, fracture_force=1e6)
    peaks = []
    for mat in (base, replace(base, chip_rate=0.5, chip_amp=(2.0, 2.0))):  # half the chip fragments break out
        g = _model(precut=(1.08, 1.0, TOP - depth + R), material=mat)
        peaks.append(_traverse(g, depth, 1.5e-3, 6.0)[1500:, 0].mean())
    assert peaks[1] > 1.2 * peaks[0]


def test_fracture_limit_bounds_the_tooth_force():
    depth = 0.013
    peaks = []
    for cap in (1e6, 60.0):
        mat = MaterialParams(chip_rate=0.0, fracture_force=cap, field_cov=0.0)
        g = _model(precut=(1.08, 1.0, TOP - depth + R), material=mat)
        peaks.append(np.abs(_traverse(g, depth, 3e-3, 5.0)[1500:, 0]).max())
    assert peaks[1] < 0.8 * peaks[0]
    tool = ToolParams()
    in_cut = math.ceil(tool.n_teeth * math.acos(1.0 - depth / R) / (2 * math.pi)) + 2  # picks in the cut arc
    assert peaks[1] < in_cut * 60.0 * (1 + MaterialParams().kr)


def _periodic_share(material, tool, seconds=20.0):
    """Share of the 1–15 Hz energy of f_x (100 Hz samples, steady traverse) within ±0.1 Hz of the drum's
    revolution harmonics (everything a constant-speed drum repeats each turn)."""
    depth = 0.013
    g = _model(precut=(1.08, 1.0, TOP - depth + R), material=material, tool=tool)
    fx = _traverse(g, depth, 1.5e-3, seconds)[3000::10, 0]
    fx = fx - fx.mean()
    f = np.fft.rfftfreq(fx.size, 0.01)
    p = np.abs(np.fft.rfft(fx * np.hanning(fx.size))) ** 2
    band = (f >= 1.0) & (f <= 15.0)
    f_rev = tool.rpm / 60.0
    near = np.abs(f / f_rev - np.round(f / f_rev)) * f_rev <= 0.1
    return p[band & near].sum() / p[band].sum()


def test_many_picks_with_brittle_fracture_make_the_cutting_force_broadband():
    steady = {"speed_cov": 0.0, "slip": 0.0}  # constant drum speed: any periodic part stays on the harmonics
    few = _periodic_share(MaterialParams(chip_rate=0.0, pass_cov=0.05, frag_cov=0.0, miss_prob=0.0, fine_cov=0.0),
                          ToolParams(n_teeth=4, lacing=4.0, **steady))
    many = _periodic_share(MaterialParams(), ToolParams(**steady))
    assert few > 0.6  # a few uniform teeth: a periodic tooth-pass pulse train
    assert many < 0.35 and many < 0.5 * few  # many picks + random chip fracture: mostly a random (shot-noise) force


def test_picks_wind_helically_across_the_drum_width():
    g = _model(tool=ToolParams(n_teeth=24, lacing=4.0))
    half = 0.5 * ToolParams().width
    assert np.all(np.abs(g.tooth_y) <= 1.05 * half) and np.ptp(g.tooth_y) > 1.5 * half
    assert np.ptp(g.tooth_radius) <= 2 * ToolParams().runout + 1e-12
    # the fragment size factor is log-normal of mean ~1 with the configured spread
    h = _traverse(_model(precut=(1.08, 1.0, TOP - 0.013 + R)), 0.013, 1.5e-3, 1.0)
    assert np.abs(h[500:, 0]).max() > 1.0
