"""Table-I-style summary of an episode dataset, band energy fractions and a Fig.-5-style energy spectrum.

Per episode (paper Table I): duration, in-contact time, samples, max |f_i| with its axis, max |m_i| with its
axis, traverse length d_x, cut depth d_z and mean traverse speed E[v_x]. Definitions (``DESIGN.md``):

* **processed wrench**: ``wrench_raw`` rotated into the base frame, static-window offset removed, zero-phase
  15 Hz low-pass (order 8) over the episode (the labels of ``estimator.signal.prepare_episode``).
* **max |f|, max |m|**: the largest |f_x|, |f_y|, |f_z| (|m_x|, |m_y|, |m_z|) of the processed wrench, and the axis.
* **in-contact time**: samples with ``extras["contact"]`` / sampling rate; without that flag, samples whose
  processed |f| exceeds ``contact_threshold_n`` (reported as ``contact_source = "threshold"``).
* **d_x**: range of the drum's x position (``extras["tool_position"]``) while in contact, mm.
* **d_z**: the largest cut depth (``extras["depth"]``), mm; without it, the z range of the tool while in contact.
* **E[v_x]**: net x displacement of the tool between the first and the last in-contact sample divided by the
  in-contact time, mm/s (Table I's values equal −d_x / in-contact time; a per-sample mean of dx/dt is biased by
  the drum's vibration and the contact flicker).
  Fields that a record cannot provide are ``None`` (JSON null).
* **HF share**: each channel of the processed wrench z-normalised over the whole episode, |rFFT|² summed over
  channels and episodes; share of the energy at f > 1 Hz. **LF share** = 1 − HF share.
* **share below 15 Hz**: the same on the *raw* wrench (base frame, not denoised), energy at f <= 15 Hz.
* **energy spectrum** (Fig. 5): mean |rFFT|² of non-overlapping ``window``-sample (default 5000) raw wrench
  windows, each channel z-normalised per window, per channel.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from estimator.commands import count_noun
from estimator.episodes import Episode
from estimator.signal import denoise_wrench, remove_static_offset, wrench_sensor_to_base

__all__ = [
    "WRENCH_AXES",
    "band_energy",
    "dataset_summary",
    "energy_spectrum",
    "episode_row",
    "format_summary",
    "plot_energy_spectrum",
    "processed_wrench",
    "raw_base_wrench",
    "summary_without_spectrum",
    "write_summary",
]

WRENCH_AXES = ("fx", "fy", "fz", "mx", "my", "mz")
TREND_CUTOFF_HZ = 1.0
DENOISE_CUTOFF_HZ = 15.0


def raw_base_wrench(episode: Episode) -> np.ndarray:
    """Raw wrench rotated into the base frame (not offset-corrected, not denoised); (N, 6) N / Nm."""
    return wrench_sensor_to_base(episode.wrench_raw, episode.sensor_rotation)


def processed_wrench(episode: Episode) -> np.ndarray:
    """Base frame, static-window offset removed, 15 Hz zero-phase low-pass; (N, 6) N / Nm."""
    wrench = remove_static_offset(raw_base_wrench(episode), episode.t, episode.metadata["static_window_s"])
    return denoise_wrench(wrench, episode.sampling_rate_hz, DENOISE_CUTOFF_HZ)


def _none_if_nan(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def episode_row(
    episode: Episode, contact_threshold_n: float = 20.0, wrench: np.ndarray | None = None
) -> dict[str, Any]:
    """The Table-I row of one episode (see the module docstring for every definition)."""
    fs = episode.sampling_rate_hz
    wrench = processed_wrench(episode) if wrench is None else wrench
    n = episode.n_samples
    if "contact" in episode.extras:
        contact = np.asarray(episode.extras["contact"]).reshape(n).astype(bool)
        contact_source = "flag"
    else:
        contact = np.linalg.norm(wrench[:, :3], axis=1) > contact_threshold_n
        contact_source = "threshold"
    abs_f, abs_m = np.abs(wrench[:, :3]), np.abs(wrench[:, 3:])
    f_axis, m_axis = int(np.argmax(abs_f.max(axis=0))), int(np.argmax(abs_m.max(axis=0)))
    d_x = d_z = mean_vx = float("nan")
    if "tool_position" in episode.extras and contact.any():
        tool = np.asarray(episode.extras["tool_position"], dtype=np.float64)
        x_contact = tool[contact, 0]
        d_x = 1e3 * float(x_contact.max() - x_contact.min())
        contact_idx = np.flatnonzero(contact)
        net_dx = float(tool[contact_idx[-1], 0] - tool[contact_idx[0], 0])
        mean_vx = 1e3 * net_dx / (float(contact.sum()) / fs)
        if "depth" not in episode.extras:
            z_contact = tool[contact, 2]
            d_z = 1e3 * float(z_contact.max() - z_contact.min())
    if "depth" in episode.extras:
        d_z = 1e3 * float(np.max(episode.extras["depth"]))
    return {
        "name": episode.name,
        "session": str(episode.metadata.get("session", "unknown")),
        "duration_s": round(episode.duration_s, 3),
        "in_contact_s": round(float(contact.sum()) / fs, 3),
        "contact_source": contact_source,
        "n_samples": n,
        "max_force_n": float(abs_f.max()),
        "max_force_axis": WRENCH_AXES[f_axis],
        "max_moment_nm": float(abs_m.max()),
        "max_moment_axis": WRENCH_AXES[3 + m_axis],
        "d_x_mm": _none_if_nan(d_x),
        "d_z_mm": _none_if_nan(d_z),
        "mean_vx_mm_s": _none_if_nan(mean_vx),
    }


def _znorm(x: np.ndarray) -> np.ndarray:
    std = x.std(axis=0)
    return (x - x.mean(axis=0)) / np.where(std > 0, std, 1.0)


def band_energy(
    wrenches: Iterable[np.ndarray], fs_hz: float, split_hz: float, window: int | None = None
) -> tuple[float, float]:
    """Energy of z-normalised channels at f <= ``split_hz`` and f > ``split_hz``, summed over arrays and channels.

    Args:
        wrenches: (N_i, C) arrays (one per episode) sampled at ``fs_hz``.
        window: None (DESIGN.md's fidelity protocol): each array is z-normalised and transformed whole. A number of
            samples: each array is cut into non-overlapping windows of that length (the remainder dropped; an array
            shorter than one window counts whole), each z-normalised and transformed on its own — the paper's
            Fig. 5 protocol (5,000-step windows), which leaves out variation slower than a window.

    Returns:
        ``(low, high)`` energies; shares are ``low / (low + high)`` etc.
    """
    if window is not None and not (isinstance(window, int | np.integer) and window >= 2):
        raise ValueError(f"band_energy: window must be None or an integer >= 2 samples, got {window!r}")
    low = high = 0.0
    for w in wrenches:
        w = np.asarray(w, dtype=np.float64)
        n = w.shape[0] if window is None or w.shape[0] < window else int(window)
        freqs = np.fft.rfftfreq(n, d=1.0 / fs_hz)
        for start in range(0, w.shape[0] - n + 1, n):
            spectrum = np.abs(np.fft.rfft(_znorm(w[start : start + n]), axis=0)) ** 2
            low += float(spectrum[freqs <= split_hz].sum())
            high += float(spectrum[freqs > split_hz].sum())
    return low, high


def energy_spectrum(wrenches: Sequence[np.ndarray], fs_hz: float, window: int = 5000) -> tuple[np.ndarray, np.ndarray]:
    """Mean energy spectrum of non-overlapping windows (Fig. 5): ``(freqs (F,), energy (F, C))``.

    Each channel is z-normalised per window before the rFFT. The window shrinks to the shortest array when one is
    shorter than ``window`` samples.
    """
    window = int(min([window] + [w.shape[0] for w in wrenches]))
    if window < 2:
        raise ValueError(f"energy_spectrum: need windows of at least 2 samples, got {window}")
    total, count = None, 0
    for w in wrenches:
        for start in range(0, w.shape[0] - window + 1, window):
            seg = _znorm(np.asarray(w[start : start + window], dtype=np.float64))
            energy = np.abs(np.fft.rfft(seg, axis=0)) ** 2
            total = energy if total is None else total + energy
            count += 1
    assert total is not None
    return np.fft.rfftfreq(window, d=1.0 / fs_hz), total / count


def dataset_summary(
    episodes: Iterable[Episode], contact_threshold_n: float = 20.0, spectrum_window: int = 5000
) -> dict[str, Any]:
    """Summary of ``episodes``: ``{"episodes": rows, "totals", "sessions", "band_energy", "spectrum"}``.

    ``spectrum`` holds ``freqs_hz`` and the per-channel ``energy`` lists for :func:`plot_energy_spectrum`.
    Episodes are processed one at a time (memory ~ one episode).
    """
    rows, processed, raw = [], [], []
    fs_values = set()
    for episode in episodes:
        wrench = processed_wrench(episode)
        rows.append(episode_row(episode, contact_threshold_n, wrench))
        processed.append(wrench.astype(np.float32))
        raw.append(raw_base_wrench(episode).astype(np.float32))
        fs_values.add(episode.sampling_rate_hz)
    if not rows:
        raise ValueError("dataset_summary: no episodes")
    if len(fs_values) != 1:
        raise ValueError(f"dataset_summary: episodes have different sampling rates {sorted(fs_values)} Hz")
    fs = fs_values.pop()
    lf, hf = band_energy(processed, fs, TREND_CUTOFF_HZ)
    below, above = band_energy(raw, fs, DENOISE_CUTOFF_HZ)
    freqs, energy = energy_spectrum(raw, fs, spectrum_window)
    sessions: dict[str, dict[str, Any]] = {}
    for session in sorted({r["session"] for r in rows}):
        sel = [r for r in rows if r["session"] == session]
        sessions[session] = {
            "n_episodes": len(sel),
            "duration_s": round(sum(r["duration_s"] for r in sel), 3),
            "mean_max_force_n": float(np.mean([r["max_force_n"] for r in sel])),
            "mean_max_moment_nm": float(np.mean([r["max_moment_nm"] for r in sel])),
        }
    return {
        "episodes": rows,
        "totals": {
            "n_episodes": len(rows),
            "duration_s": round(sum(r["duration_s"] for r in rows), 3),
            "in_contact_s": round(sum(r["in_contact_s"] for r in rows), 3),
            "n_samples": int(sum(r["n_samples"] for r in rows)),
        },
        "sessions": sessions,
        "band_energy": {
            "hf_share": hf / (lf + hf),
            "lf_share": lf / (lf + hf),
            "below_15hz_share_raw": below / (below + above),
            "trend_cutoff_hz": TREND_CUTOFF_HZ,
            "denoise_cutoff_hz": DENOISE_CUTOFF_HZ,
        },
        "spectrum": {"freqs_hz": freqs.tolist(), "energy": energy.T.tolist(), "channels": list(WRENCH_AXES)},
    }


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:,.{digits}f}"
    if isinstance(value, int):
        return f"{value:,}"
    return str(value)


def format_summary(summary: dict[str, Any]) -> str:
    """A Markdown rendering of :func:`dataset_summary` (Table I plus band shares)."""
    header = (
        "| Episode | Session | Duration [s] | In-contact [s] | Samples | max abs f [N] | max abs m [Nm] "
        "| d_x [mm] | d_z [mm] | E[v_x] [mm/s] |"
    )
    lines = [header, "|" + "---|" * 10]
    for r in summary["episodes"]:
        lines.append(
            f"| {r['name']} | {r['session']} | {_fmt(r['duration_s'])} | {_fmt(r['in_contact_s'])} | "
            f"{_fmt(r['n_samples'])} | {r['max_force_axis']}={r['max_force_n']:.0f} | "
            f"{r['max_moment_axis']}={r['max_moment_nm']:.0f} | {_fmt(r['d_x_mm'])} | {_fmt(r['d_z_mm'])} | "
            f"{_fmt(r['mean_vx_mm_s'])} |"
        )
    tot = summary["totals"]
    lines.append(
        f"| Total | - | {_fmt(tot['duration_s'])} | {_fmt(tot['in_contact_s'])} | {_fmt(tot['n_samples'])} "
        "| - | - | - | - | - |"
    )
    band = summary["band_energy"]
    lines += [
        "",
        f"HF (> {band['trend_cutoff_hz']:g} Hz) share of processed wrench energy: {100 * band['hf_share']:.2f} % "
        f"(LF {100 * band['lf_share']:.2f} %)",
        f"Share of raw wrench energy at <= {band['denoise_cutoff_hz']:g} Hz: "
        f"{100 * band['below_15hz_share_raw']:.2f} %",
    ]
    for session, s in summary["sessions"].items():
        lines.append(
            f"{session}: {count_noun(s['n_episodes'], 'episode')}, {s['duration_s']:.1f} s, "
            f"mean max abs f {s['mean_max_force_n']:.0f} N, "
            f"mean max abs m {s['mean_max_moment_nm']:.0f} Nm"
        )
    return "\n".join(lines)


def plot_energy_spectrum(summary: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Save the Fig.-5-style energy spectrum (log energy vs frequency, one line per channel) as an image."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = summary["spectrum"]
    freqs = np.asarray(spec["freqs_hz"])
    fig, ax = plt.subplots(figsize=(7.0, 3.6), dpi=120)
    for name, energy in zip(spec["channels"], spec["energy"], strict=True):
        ax.semilogy(freqs[1:], np.asarray(energy)[1:], lw=0.8, label=name)
    band = summary["band_energy"]
    ax.axvline(band["trend_cutoff_hz"], color="k", ls="--", lw=0.8, label=f"f_c = {band['trend_cutoff_hz']:g} Hz")
    ax.axvline(band["denoise_cutoff_hz"], color="k", ls=":", lw=0.8, label=f"f_c^dn = {band['denoise_cutoff_hz']:g} Hz")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("energy |F(W)|² (z-normalised)")
    ax.set_title(f"Raw wrench energy spectrum (HF share {100 * band['hf_share']:.1f} %)")
    ax.set_xlim(freqs[1], freqs[-1])
    ax.legend(ncol=4, fontsize=7, loc="upper right")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def summary_without_spectrum(summary: dict[str, Any]) -> dict[str, Any]:
    """``summary`` minus the bulky ``spectrum`` entry (what ``--json`` prints and ``summary.json`` holds)."""
    return {k: v for k, v in summary.items() if k != "spectrum"}


def write_summary(summary: dict[str, Any], directory: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``summary.json``, ``summary.md``, ``energy_spectrum.json`` and ``.png`` into ``directory``.

    Returns:
        ``{"json", "markdown", "spectrum", "figure"}`` -> path written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": directory / "summary.json",
        "markdown": directory / "summary.md",
        "spectrum": directory / "energy_spectrum.json",
        "figure": directory / "energy_spectrum.png",
    }
    paths["json"].write_text(json.dumps(summary_without_spectrum(summary), indent=1) + "\n", encoding="utf-8")
    paths["spectrum"].write_text(json.dumps(summary["spectrum"]) + "\n", encoding="utf-8")
    paths["markdown"].write_text(format_summary(summary) + "\n", encoding="utf-8")
    plot_energy_spectrum(summary, paths["figure"])
    return paths
