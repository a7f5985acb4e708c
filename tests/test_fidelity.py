"""Fidelity of the simulated data against the paper's real data (issue 3 acceptance bands).

The first test checks one short episode; the second generates the default 12-episode dataset (6 soft + 6 stiff,
plan-driven durations, ~60 min of robot time, ~90 s on 2 cores) and checks every band. Both run in CI;
``benchmarks/bench_fidelity.py`` prints the same figures for the default dataset and for seeds 1-3.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from fdn_env.dataset import simulate_episode
from fdn_env.fidelity import TARGETS, dataset_figures, episode_figures, leave_one_out_r2
from fdn_env.generate import default_specs


def test_short_episode_statistics_are_in_band():
    ep = simulate_episode(21, "soft", seconds=30)
    fig = episode_figures(ep)
    assert fig["in_contact_s"] > 15.0
    assert 50.0 < fig["max_force_n"] < 400.0 and fig["max_force_axis"] == "x"
    assert 10.0 < fig["max_moment_nm"] < 120.0
    # band-limited below 15 Hz by physical parts (tool mount, oil columns, decimation filter); the HF share is
    # checked on the whole default dataset below
    lo15 = fig["energy_le_15hz_raw"] / (fig["energy_le_15hz_raw"] + fig["energy_gt_15hz_raw"])
    assert lo15 >= TARGETS["below_15hz_share_min"]
    assert abs(fig["mean_vx_m_s"]) == pytest.approx(1.5e-3, rel=0.5)
    # the drum stays in the cut while it is fed along it; a recorded episode without phase codes has no figure
    assert fig["traverse_contact_share"] >= TARGETS["traverse_contact_min"]
    del ep.extras["phase"]
    assert np.isnan(episode_figures(ep)["traverse_contact_share"])
    ep.extras["phase"] = np.zeros(ep.n_samples, dtype=np.int8)  # all "static": no traverse to score
    assert np.isnan(episode_figures(ep)["traverse_contact_share"])
    # below the tool mount's resonance the processed F/T reading follows the contact wrench (offset removal works,
    # noise is small); above it the sensor sees the mount's spring-damper force, not the contact force
    import scipy.signal

    from fdn_env.fidelity import processed_wrench

    sos = scipy.signal.butter(4, 1.0, fs=ep.sampling_rate_hz, output="sos")
    proc = scipy.signal.sosfiltfilt(sos, processed_wrench(ep), axis=0)
    truth = scipy.signal.sosfiltfilt(sos, ep.extras["wrench_true_base"], axis=0)
    c = ep.extras["contact"]
    for j in (0, 2, 4):  # fx, fz, my: the planar cutting wrench
        assert np.corrcoef(proc[c, j], truth[c, j])[0, 1] > 0.95


def _episode(spec):
    ep = simulate_episode(seed=spec.seed, session=spec.session, seconds=spec.seconds)
    ep.metadata["name"] = spec.name
    return ep


@pytest.fixture(scope="module")
def default_dataset():
    """The default dataset (``fdn simulate`` seed 0, the one the README reports; ~90 s on 2 cores)."""
    with ProcessPoolExecutor(2) as ex:
        episodes = list(ex.map(_episode, default_specs(seed=0)))
    return episodes, dataset_figures(episodes)


def test_default_dataset_meets_the_fidelity_targets(default_dataset):
    """Every band of the paper's real data (Table I / VI, Fig. 5) but the HF share (below)."""
    episodes, fig = default_dataset
    assert fig["below_15hz_share"] >= TARGETS["below_15hz_share_min"], fig["below_15hz_share"]
    soft = [p for p in fig["episodes"] if p["session"] == "soft"]
    stiff = [p for p in fig["episodes"] if p["session"] == "stiff"]
    for p in fig["episodes"]:
        assert 150.0 <= p["duration_s"] <= 600.0, p
        assert TARGETS["max_force_n"][0] <= p["max_force_n"] <= TARGETS["max_force_n"][1], p
        assert TARGETS["max_moment_nm"][0] <= p["max_moment_nm"] <= TARGETS["max_moment_nm"][1], p
        assert TARGETS["d_z_m"][0] <= p["d_z_m"] <= TARGETS["d_z_m"][1], p
        assert TARGETS["d_x_m"][0] <= p["d_x_m"] <= TARGETS["d_x_m"][1], p
        assert TARGETS["abs_mean_vx_m_s"][0] <= abs(p["mean_vx_m_s"]) <= TARGETS["abs_mean_vx_m_s"][1], p
        assert p["traverse_contact_share"] >= TARGETS["traverse_contact_min"], p
    assert np.mean([p["max_force_n"] for p in stiff]) > np.mean([p["max_force_n"] for p in soft])
    assert np.mean([p["max_moment_nm"] for p in stiff]) > np.mean([p["max_moment_nm"] for p in soft])
    r2 = leave_one_out_r2(episodes)
    assert np.median(list(r2.values())) >= TARGETS["loo_r2_median_min"], r2


@pytest.mark.xfail(strict=True, reason="known gap (issue 7): one soft episode's leave-one-out R² of [Δp, q] -> 1 Hz "
                   "wrench is below 0.4 (soft-1, 0.32): Δp does not see the chamber-pressure level, and the static "
                   "window the regression is referenced to holds a level and a stiction offset from each episode's "
                   "history, so the weakest episodes carry an f_z offset; with the load pressure every episode is "
                   ">= 0.95 (README, fidelity table; docs/dev/issue7_loo_by_signal.py, issue7_loo_centring.py)")
def test_default_dataset_pressures_explain_every_episodes_wrench(default_dataset):
    """Leave-one-out R² of a linear map [Δp, q] -> 1 Hz wrench in contact >= 0.4 for every episode."""
    episodes, _ = default_dataset
    r2 = leave_one_out_r2(episodes)
    assert min(r2.values()) >= TARGETS["loo_r2_each_min"], r2


@pytest.mark.xfail(strict=True, reason="known gap (issue 7): HF (> 1 Hz) share ~70 % on the sensor and ~67 % on "
                   "the noise-free contact wrench (benchmarks/bench_fidelity.py; target 78-92 %): the simulated "
                   "cutting force carries too little 1-15 Hz energy against its slow trend")
def test_default_dataset_hf_share(default_dataset):
    """HF share in the paper's band on the sensor reading and on the noise-free true (contact) wrench, so that it is
    neither sensor noise nor mount ringing."""
    _, fig = default_dataset
    lo, hi = TARGETS["hf_share"]
    assert lo <= fig["hf_share"] <= hi, fig["hf_share"]
    assert lo <= fig["hf_share_true"] <= hi, fig["hf_share_true"]


def test_the_hf_deficit_is_slower_than_the_papers_windows(default_dataset):
    """The diagnostic beside the HF share: on the paper's Fig. 5 protocol (5,000-step windows, each z-normalised)
    the sensor's HF share is in the paper's band, i.e. the whole-episode deficit is variation slower than 50 s (the
    plunge's force hump, contact on/off), and the raw band limit holds there too."""
    _, fig = default_dataset
    lo, hi = TARGETS["hf_share"]
    assert fig["hf_share_windowed"] > fig["hf_share"] + 0.05, fig["hf_share_windowed"]
    assert lo <= fig["hf_share_windowed"] <= hi, fig["hf_share_windowed"]
    assert fig["below_15hz_share_windowed"] >= TARGETS["below_15hz_share_min"], fig["below_15hz_share_windowed"]
