"""Tests for the Table-I-style dataset summary (fdn_env/dataset_stats.py) and `fdn dataset-stats`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from estimator.episodes import Episode, save_dataset
from estimator.testing import synthetic_episode
from fdn_env.authors_layout import write_authors_episode
from fdn_env.cli import main
from fdn_env.dataset_stats import (
    band_energy,
    dataset_summary,
    energy_spectrum,
    episode_row,
    format_summary,
    processed_wrench,
    write_summary,
)

FS = 100.0


def _episode(n: int = 4000, session: str = "soft", seed: int = 0, rotate: bool = False) -> Episode:
    """An episode with a known wrench: contact from 10 s on, a 0.2 Hz trend and a 5 Hz vibration."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    contact = t >= 10.0
    wrench_base = np.zeros((n, 6))
    amp = 3.0 if session == "stiff" else 1.0
    wrench_base[:, 1] = amp * contact * (100.0 + 20.0 * np.sin(2 * np.pi * 0.2 * t) + 30.0 * np.sin(2 * np.pi * 5 * t))
    wrench_base[:, 0] = amp * contact * 40.0
    wrench_base[:, 5] = amp * contact * (25.0 + 5.0 * np.sin(2 * np.pi * 5 * t))
    wrench_base[:, 2] = 0.5 * np.sin(2 * np.pi * 3 * t)
    wrench_base[:, 3] = 0.5 * np.sin(2 * np.pi * 4 * t)
    wrench_base[:, 4] = 0.5 * np.sin(2 * np.pi * 6 * t)
    rot = np.eye(3)
    if rotate:  # sensor frame rotated 90 deg about z: f_base = R f_sensor
        rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    bias = np.array([5.0, -3.0, 2.0, 0.5, 0.1, -0.2])
    raw = np.concatenate([wrench_base[:, :3] @ rot, wrench_base[:, 3:] @ rot], axis=1) + bias
    x = np.where(contact, 1.3 - 1.5e-3 * (t - 10.0), 1.3)
    tool = np.stack([x, np.zeros(n), 0.1 - 1e-4 * contact * (t - 10.0)], axis=1)
    depth = np.clip(1e-3 * np.maximum(t - 10.0, 0.0), 0.0, 0.012)
    metadata = {
        "name": f"{session}-{seed}",
        "robot": "test",
        "session": session,
        "seed": seed,
        "version": "0",
        "sampling_rate_hz": FS,
        "material": {},
        "static_window_s": [1.0, 5.0],
    }
    return Episode(
        t=t,
        q=np.tile(rng.normal(size=6), (n, 1)),
        u=rng.normal(size=(n, 6)),
        wrench_raw=raw,
        sensor_rotation=np.broadcast_to(rot, (n, 3, 3)).copy(),
        sensor_position=np.zeros((n, 3)),
        metadata=metadata,
        extras={"contact": contact, "tool_position": tool, "depth": depth},
    )


def test_episode_row_matches_the_constructed_signals():
    ep = _episode(rotate=True)
    row = episode_row(ep)
    assert row["n_samples"] == 4000
    assert row["duration_s"] == pytest.approx(39.99)
    assert row["in_contact_s"] == pytest.approx(30.0)
    assert row["contact_source"] == "flag"
    assert row["max_force_axis"] == "fy"
    assert row["max_force_n"] == pytest.approx(150.0, rel=0.03)  # offset removed, rotation undone
    assert row["max_moment_axis"] == "mz"
    assert row["max_moment_nm"] == pytest.approx(30.0, rel=0.03)
    assert row["d_x_mm"] == pytest.approx(1.5 * 29.99, rel=1e-3)
    assert row["d_z_mm"] == pytest.approx(12.0)
    assert row["mean_vx_mm_s"] == pytest.approx(-1.5, rel=0.02)


def test_processed_wrench_is_offset_free_in_the_static_window():
    ep = _episode()
    w = processed_wrench(ep)
    static = (ep.t >= 1.0) & (ep.t <= 5.0)
    assert np.all(np.abs(w[static, :2].mean(axis=0)) < 0.5)


def test_rows_without_ground_truth_extras():
    ep = _episode()
    ep.extras = {}
    row = episode_row(ep, contact_threshold_n=20.0)
    assert row["contact_source"] == "threshold"
    assert row["in_contact_s"] == pytest.approx(30.0, abs=0.5)
    assert row["d_x_mm"] is None and row["d_z_mm"] is None and row["mean_vx_mm_s"] is None


def test_band_energy_of_pure_tones():
    t = np.arange(2000) / FS
    slow = np.sin(2 * np.pi * 0.5 * t)[:, None]
    fast = np.sin(2 * np.pi * 5.0 * t)[:, None]
    low, high = band_energy([slow], FS, 1.0)
    assert high / (low + high) < 0.01
    low, high = band_energy([fast], FS, 1.0)
    assert high / (low + high) > 0.99
    low, high = band_energy([np.hstack([slow, fast])], FS, 1.0)
    assert high / (low + high) == pytest.approx(0.5, abs=0.01)


def test_windowed_band_energy_leaves_out_variation_slower_than_a_window():
    """The paper's Fig. 5 protocol (z-normalised windows): a step between two levels (at 75 s of 200 s) with a 5 Hz
    vibration on top is mostly low-frequency energy over the whole record, mostly vibration inside 50 s windows."""
    t = np.arange(20000) / FS
    level = np.where(t < 75.0, 0.0, 10.0)
    w = (level + np.sin(2 * np.pi * 5.0 * t))[:, None]
    low, high = band_energy([w], FS, 1.0)
    assert high / (low + high) < 0.05
    low, high = band_energy([w], FS, 1.0, window=5000)
    assert 0.7 < high / (low + high) < 0.8  # three of four windows are vibration alone, one holds the step
    # an array no longer than the window counts whole; the remainder beyond the last full window is dropped
    assert band_energy([w], FS, 1.0, window=20000) == pytest.approx(band_energy([w], FS, 1.0))
    assert band_energy([w[:12000]], FS, 1.0, window=5000) == pytest.approx(band_energy([w[:10000]], FS, 1.0, 5000))
    with pytest.raises(ValueError, match="window"):
        band_energy([w], FS, 1.0, window=1)


def test_energy_spectrum_peaks_at_the_tone():
    t = np.arange(6000) / FS
    w = np.stack([np.sin(2 * np.pi * 7.0 * t)] * 6, axis=1)
    freqs, energy = energy_spectrum([w], FS, window=5000)
    assert freqs.shape == (2501,) and energy.shape == (2501, 6)
    assert freqs[np.argmax(energy[:, 0])] == pytest.approx(7.0, abs=0.02)
    freqs_short, _ = energy_spectrum([w[:1000]], FS, window=5000)
    assert freqs_short.shape == (501,)


def test_dataset_summary_and_files(tmp_path):
    eps = [_episode(session="soft", seed=0), _episode(session="stiff", seed=1), _episode(session="soft", seed=2)]
    summary = dataset_summary(eps, spectrum_window=2000)
    assert summary["totals"]["n_episodes"] == 3
    assert summary["totals"]["n_samples"] == 12000
    assert summary["totals"]["in_contact_s"] == pytest.approx(90.0)
    assert summary["sessions"]["stiff"]["mean_max_force_n"] > 2.5 * summary["sessions"]["soft"]["mean_max_force_n"]
    band = summary["band_energy"]
    assert 0.0 < band["hf_share"] < 1.0
    assert band["hf_share"] + band["lf_share"] == pytest.approx(1.0)
    assert band["below_15hz_share_raw"] > 0.95  # all tones are below 15 Hz
    text = format_summary(summary)
    assert "| stiff-1 | stiff |" in text and "fy=450" in text and "Total" in text
    paths = write_summary(summary, tmp_path / "out")
    for path in paths.values():
        assert path.is_file() and path.stat().st_size > 0
    saved = json.loads(paths["json"].read_text())
    assert "spectrum" not in saved and saved["totals"]["n_samples"] == 12000
    assert len(json.loads(paths["spectrum"].read_text())["energy"]) == 6


def test_different_sampling_rates_are_rejected():
    a = synthetic_episode(500, seed=0)
    b = synthetic_episode(500, seed=1, fs_hz=50.0)
    with pytest.raises(ValueError, match="different sampling rates"):
        dataset_summary([a, b])


def test_cli_table_and_json(tmp_path, capsys):
    save_dataset([_episode(seed=0), _episode(session="stiff", seed=1)], tmp_path / "ds")
    assert main(["dataset-stats", str(tmp_path / "ds")]) == 0
    out = capsys.readouterr().out
    assert "| soft-0 | soft |" in out and "HF (> 1 Hz) share" in out
    assert main(["dataset-stats", str(tmp_path / "ds"), "--json", "--figure", str(tmp_path / "fig.png")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in doc["episodes"]] == ["soft-0", "stiff-1"]
    assert (tmp_path / "fig.png").is_file()


def test_cli_reads_the_authors_layout(tmp_path, capsys):
    rng = np.random.default_rng(0)
    n = 1500
    ft = np.zeros((n, 6))
    ft[:, 0] = 80.0 * (np.arange(n) > 500)
    arrays = {"dq": np.zeros((n, 6)), "q0": np.tile(rng.normal(size=6), (n, 1)), "ft": ft, "dp": np.ones((n, 6))}
    write_authors_episode(tmp_path, "Ground_2nd_Test_3_20221020", arrays)
    assert main(["dataset-stats", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    row = doc["episodes"][0]
    assert row["session"] == "stiff" and row["max_force_axis"] == "fx"
    assert row["max_force_n"] == pytest.approx(80.0, rel=0.1)


def test_cli_error_on_missing_dir(tmp_path, capsys):
    assert main(["dataset-stats", str(tmp_path / "none")]) == 1
    assert "does not exist" in capsys.readouterr().err
