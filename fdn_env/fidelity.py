"""Fidelity figures of simulated episodes against the paper's real data (DESIGN.md "How the fidelity figures are
measured"), used by the fidelity tests and the simulator calibration.

Processed wrench = raw F/T rotated to the base frame, static-window mean removed, zero-phase FFT low-pass at 15 Hz
(``estimator.signal.lowpass``, order 8). Energy shares are computed on per-channel z-normalised signals, summed over
channels and episodes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimator.episodes import Episode
from estimator.signal import lowpass, remove_static_offset
from fdn_env.dataset_stats import band_energy, episode_row, processed_wrench, raw_base_wrench

__all__ = [
    "base_wrench", "processed_wrench", "traverse_contact_share", "episode_figures", "dataset_figures",
    "leave_one_out_r2", "pooled_share", "TARGETS", "PAPER_WINDOW",
]

#: acceptance bands of issue 3 (SI units)
TARGETS = {
    "hf_share": (0.78, 0.92),
    "below_15hz_share_min": 0.90,
    "max_force_n": (80.0, 700.0),
    "max_moment_nm": (20.0, 200.0),
    "d_z_m": (0.010, 0.017),
    "d_x_m": (0.130, 0.240),
    "abs_mean_vx_m_s": (0.3e-3, 1.7e-3),
    "regression_r2_min": 0.5,
    "loo_r2_median_min": 0.7,
    "loo_r2_each_min": 0.4,
    # stable contact (issue 7, "stable, physical contact"): a drum fed along the cut that is out of contact for
    # more than 5 % of its traverse is bouncing, and the 1-15 Hz energy it adds is contact loss, not vibration
    "traverse_contact_min": 0.95,
}


#: window of the paper's Fig. 5 spectrum, samples (5,000 steps = 50 s at 100 Hz)
PAPER_WINDOW = 5000


def base_wrench(episode: Episode) -> np.ndarray:
    """(N, 6) raw wrench in the base frame with the static-window mean removed (not denoised)."""
    return remove_static_offset(raw_base_wrench(episode), episode.t, episode.metadata["static_window_s"])


def traverse_contact_share(episode: Episode) -> float:
    """Share of the operator's traverse phase (``extras["phase"]``) the drum spends in contact; NaN without phases.

    Simulated episodes carry the phase codes of ``fdn_env.operator.PHASES`` (named in ``metadata["phase_names"]``);
    recorded ones do not. ``contact`` is "some pick is in the material", so the figure tells a bouncing drum only
    where picks overlap in the cut, as on the sessions' 25–49-pick drums; on a drum of a few picks the gaps between
    them count too.
    """
    names = episode.metadata.get("phase_names")
    phase, contact = episode.extras.get("phase"), episode.extras.get("contact")
    if not names or "traverse" not in names or phase is None or contact is None:
        return float("nan")
    traverse = np.asarray(phase) == names.index("traverse")
    return float(np.mean(np.asarray(contact)[traverse] > 0)) if traverse.any() else float("nan")


def episode_figures(episode: Episode) -> dict:
    """Table-I-style figures of one episode in SI units (``fdn_env.dataset_stats.episode_row``) plus band energies."""
    fs = episode.sampling_rate_hz
    proc = processed_wrench(episode)
    row = episode_row(episode, wrench=proc)
    lo1, hi1 = band_energy([proc], fs, 1.0)
    raw = raw_base_wrench(episode)
    lo15, hi15 = band_energy([raw], fs, 15.0)
    true = lowpass(np.asarray(episode.extras["wrench_true_base"]), 15.0, fs)
    lo1_true, hi1_true = band_energy([true], fs, 1.0)
    # the paper's Fig. 5 protocol (a diagnostic beside DESIGN.md's whole-episode figures): 5,000-step windows
    lo1_w, hi1_w = band_energy([proc], fs, 1.0, window=PAPER_WINDOW)
    lo1_true_w, hi1_true_w = band_energy([true], fs, 1.0, window=PAPER_WINDOW)
    lo15_w, hi15_w = band_energy([raw], fs, 15.0, window=PAPER_WINDOW)

    def metres(mm: float | None) -> float:
        return float("nan") if mm is None else mm * 1e-3

    return {
        "name": row["name"],
        "session": row["session"],
        "duration_s": row["duration_s"],
        "in_contact_s": row["in_contact_s"],
        "max_force_n": row["max_force_n"],
        "max_force_axis": row["max_force_axis"][1],
        "max_moment_nm": row["max_moment_nm"],
        "max_moment_axis": row["max_moment_axis"][1],
        "d_x_m": metres(row["d_x_mm"]),
        "d_z_m": metres(row["d_z_mm"]),
        "mean_vx_m_s": metres(row["mean_vx_mm_s"]),
        "energy_le_1hz": lo1,
        "energy_gt_1hz": hi1,
        "energy_le_15hz_raw": lo15,
        "energy_gt_15hz_raw": hi15,
        "energy_le_1hz_true": lo1_true,
        "energy_gt_1hz_true": hi1_true,
        "energy_le_1hz_win": lo1_w,
        "energy_gt_1hz_win": hi1_w,
        "energy_le_1hz_true_win": lo1_true_w,
        "energy_gt_1hz_true_win": hi1_true_w,
        "energy_le_15hz_raw_win": lo15_w,
        "energy_gt_15hz_raw_win": hi15_w,
        "traverse_contact_share": traverse_contact_share(episode),
    }


def _regression_r2(train: Sequence[Episode], test: Episode) -> float:
    """Pooled R² of a linear map [Δp, q] -> 1 Hz-low-passed processed wrench, fitted on ``train`` (contact only)."""

    def xy(ep: Episode) -> tuple[np.ndarray, np.ndarray]:
        fs = ep.sampling_rate_hz
        t1, t2 = ep.metadata["static_window_s"]
        m = (ep.t >= t1) & (ep.t <= t2)
        u = ep.u - ep.u[m].mean(0)
        q = ep.q - ep.q[m].mean(0)
        x = np.concatenate([lowpass(u, 1.0, fs), lowpass(q, 1.0, fs)], axis=1)
        y = lowpass(base_wrench(ep), 1.0, fs)
        c = np.asarray(ep.extras["contact"], dtype=bool)
        return x[c], y[c]

    xs, ys = zip(*(xy(e) for e in train), strict=True)
    x_tr, y_tr = np.concatenate(xs), np.concatenate(ys)
    mu, sd = x_tr.mean(0), x_tr.std(0) + 1e-12
    coef, *_ = np.linalg.lstsq(np.c_[(x_tr - mu) / sd, np.ones(len(x_tr))], y_tr, rcond=None)
    x_te, y_te = xy(test)
    pred = np.c_[(x_te - mu) / sd, np.ones(len(x_te))] @ coef
    sse = ((pred - y_te) ** 2).sum()
    sst = ((y_te - y_te.mean(0)) ** 2).sum()
    return float(1.0 - sse / sst)


def pooled_share(figures: Sequence[dict], band: str) -> float:
    """Share of the energy above the split, pooled over episodes (and channels) of :func:`episode_figures` rows:
    ``band`` names the key pair ``energy_le_<band>`` / ``energy_gt_<band>`` (e.g. ``"1hz"``, ``"15hz_raw_win"``)."""
    lo = sum(f[f"energy_le_{band}"] for f in figures)
    hi = sum(f[f"energy_gt_{band}"] for f in figures)
    return hi / (lo + hi)


def dataset_figures(episodes: Sequence[Episode], test_names: Sequence[str] | None = None) -> dict:
    """Per-episode figures, pooled energy shares and the Δp regression R² on held-out episodes.

    Args:
        episodes: the dataset.
        test_names: held-out episode names for the regression (default: the first episode of each session).
    """
    per = [episode_figures(e) for e in episodes]
    if test_names is None:
        seen: dict[str, str] = {}
        for e in episodes:
            seen.setdefault(str(e.metadata.get("session")), e.name)
        test_names = list(seen.values())
    r2 = {}
    for name in test_names:
        test = [e for e in episodes if e.name == name]
        train = [e for e in episodes if e.name not in test_names]
        if test and train:
            r2[name] = _regression_r2(train, test[0])
    return {
        "episodes": per,
        "hf_share": pooled_share(per, "1hz"),
        "hf_share_true": pooled_share(per, "1hz_true"),
        "below_15hz_share": 1.0 - pooled_share(per, "15hz_raw"),
        "hf_share_windowed": pooled_share(per, "1hz_win"),
        "hf_share_true_windowed": pooled_share(per, "1hz_true_win"),
        "below_15hz_share_windowed": 1.0 - pooled_share(per, "15hz_raw_win"),
        "regression_r2": r2,
    }


def leave_one_out_r2(episodes: Sequence[Episode]) -> dict[str, float]:
    """``{name: R²}`` of the [Δp, q] -> 1 Hz wrench map fitted on all other episodes (in contact)."""
    return {e.name: _regression_r2([o for o in episodes if o is not e], e) for e in episodes}
