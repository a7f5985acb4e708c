"""Metrics of one force-tracking episode (contract §5), shared by ``fdn eval-policy`` and ``fdn closed-loop``.

All inputs are per-tick arrays of the scored part of an episode (after the static phase), SI units.

==========================  =====  ===========================================================  ==========
key                         unit   meaning                                                       better
==========================  =====  ===========================================================  ==========
``rms_force_error_N``       N      rms of (true normal force − set-point) over ticks in contact  lower
``mean_force_error_N``      N      mean of (true normal force − set-point) in contact: the bias  closer to 0
``max_abs_force_error_N``   N      largest abs(normal force − set-point) in contact              lower
``time_over_limit_s``       s      time the true normal force is above the hard force limit      lower (0)
``removed_volume_cm3``      cm³    material removed in the episode                               higher
``rms_depth_error_mm``      mm     rms of the depth error (target depth − cut depth)             lower
``return``                  –      sum of the env's reward terms (only when given)               higher
==========================  =====  ===========================================================  ==========

:data:`METRIC_DESCRIPTIONS` holds those one-line meanings for tables.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["episode_force_metrics", "METRIC_DESCRIPTIONS", "METRIC_KEYS"]

#: metric key -> (unit, meaning, which direction is better)
METRIC_DESCRIPTIONS: dict[str, tuple[str, str, str]] = {
    "rms_force_error_N": ("N", "rms of true normal force minus set-point while in contact", "lower is better"),
    "mean_force_error_N": ("N", "mean of true normal force minus set-point while in contact: the loop's bias "
                           "(negative: pushes too little)", "closer to 0"),
    "max_abs_force_error_N": ("N", "largest absolute normal-force error while in contact", "lower is better"),
    "time_over_limit_s": ("s", "time the true normal force exceeds the hard force limit", "lower is better (0)"),
    "removed_volume_cm3": ("cm³", "material removed in the episode", "higher is better"),
    "rms_depth_error_mm": ("mm", "rms of target depth minus cut depth", "lower is better"),
    "return": ("-", "sum of the env's reward terms", "higher is better"),
}
METRIC_KEYS = ("rms_force_error_N", "max_abs_force_error_N", "time_over_limit_s", "removed_volume_cm3",
               "rms_depth_error_mm")


def _vector(x: np.ndarray, name: str, n: int | None) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64).reshape(-1) if name != "contact" else np.asarray(x, dtype=bool).reshape(-1)
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"episode_force_metrics: {name} has {arr.shape[0]} samples, normal_force has {n}")
    return arr


def episode_force_metrics(
    normal_force: np.ndarray,
    setpoint: np.ndarray,
    contact: np.ndarray,
    removed_volume_m3: float,
    depth_error: np.ndarray,
    dt: float,
    force_limit: float,
    episode_return: float | None = None,
) -> dict[str, float]:
    """Contract §5 metrics of one episode (see the module docstring).

    Args:
        normal_force: (N,) true normal force, N.  setpoint: (N,) set-point, N.  contact: (N,) bool, drum engaged.
        removed_volume_m3: material removed over the episode, m³.  depth_error: (N,) target − cut depth, m.
        dt: tick period, s (> 0).  force_limit: hard normal-force limit, N.
        episode_return: the episode's return; adds the ``return`` key when given.

    Returns:
        dict of floats; force errors are NaN when the drum was never in contact.
    """
    f = _vector(normal_force, "normal_force", None)
    n = f.shape[0]
    sp = _vector(setpoint, "setpoint", n)
    c = _vector(contact, "contact", n)
    de = _vector(depth_error, "depth_error", n)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"episode_force_metrics: dt must be finite and > 0 s, got {dt!r}")
    if not math.isfinite(force_limit):
        raise ValueError(f"episode_force_metrics: force_limit must be finite, got {force_limit!r}")
    err = (f - sp)[c]
    out = {
        "rms_force_error_N": float(np.sqrt(np.mean(err**2))) if err.size else float("nan"),
        "mean_force_error_N": float(np.mean(err)) if err.size else float("nan"),
        "max_abs_force_error_N": float(np.max(np.abs(err))) if err.size else float("nan"),
        "time_over_limit_s": float(np.count_nonzero(f > force_limit) * dt),
        "removed_volume_cm3": float(removed_volume_m3) * 1e6,
        "rms_depth_error_mm": float(np.sqrt(np.mean(de**2)) * 1e3) if n else float("nan"),
    }
    if episode_return is not None:
        out["return"] = float(episode_return)
    return out
