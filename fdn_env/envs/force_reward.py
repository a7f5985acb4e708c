"""The constant-force grinding task's reward (``fdn_env/ForceGrinding-v0``).

Per 100 Hz tick the reward is the sum of five terms, each reported in ``info`` under its key
(:data:`FORCE_REWARD_TERMS`):

* ``reward_force_error`` = −``force_error_weight`` × min(|f_n − f_set| / s, ``force_error_clip``) while the drum is
  in contact, with ``f_n`` the TRUE normal contact force (N), ``f_set`` the episode's set-point and the scale
  s = ``force_error_scale`` (N), or the set-point itself when that is None (the default: a relative error, so
  episodes with different set-points weigh alike); out of contact the error is the full set-point (an agent that
  lifts off is not rewarded for it);
* ``reward_removal`` = ``removal_weight`` × material removed during the tick, cm³ (≥ 0);
* ``reward_force_limit`` = −``force_limit_weight`` × min(max(0, f_n − ``force_limit``) / ``force_limit``,
  ``force_limit_clip``);
* ``reward_workspace`` = −``workspace_weight`` while the drum centre is outside the workspace box;
* ``reward_divergence`` = −``divergence_penalty`` on the step where the physics diverges (then truncated; every
  other term 0), so diverging is never a way out of the other penalties.

The force terms are linear (L1) and capped: the true force carries the cutting process's broadband fluctuation
(tens of N) and occasional kN spikes, which must not dominate the return.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["FORCE_REWARD_TERMS", "ForceGrindingReward"]

FORCE_REWARD_TERMS = ("reward_force_error", "reward_removal", "reward_force_limit", "reward_workspace",
                      "reward_divergence")


@dataclass(frozen=True)
class ForceGrindingReward:
    """Reward weights and limits (defaults in brackets; see the module docstring).

    Attributes:
        force_error_weight: penalty per ``force_error_scale`` of |normal-force error| per tick [1.0].
        force_error_scale: normal-force error that costs ``force_error_weight`` per tick, N; None = the episode's
            set-point (relative error) [None].
        force_error_clip: cap on the scaled error per tick (bounds the penalty of a force spike) [2.0].
        removal_weight: reward per cm³ of material removed [1.0].
        force_limit: normal force above which the limit penalty starts (the hard limit), N [300.0].
        force_limit_weight: penalty per unit of relative normal-force excess per tick [5.0].
        force_limit_clip: cap on the relative excess per tick [1.0].
        workspace_weight: penalty per tick outside the workspace [10.0].
        divergence_penalty: penalty of the step on which the physics diverges [500.0].
    """

    force_error_weight: float = 1.0
    force_error_scale: float | None = None
    force_error_clip: float = 2.0
    removal_weight: float = 1.0
    force_limit: float = 300.0
    force_limit_weight: float = 5.0
    workspace_weight: float = 10.0
    force_limit_clip: float = 1.0
    divergence_penalty: float = 500.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if value is None and name == "force_error_scale":
                continue
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"ForceGrindingReward: {name} must be finite and >= 0, got {value!r}")
        for name in ("force_error_scale", "force_limit", "force_error_clip", "force_limit_clip"):
            if getattr(self, name) is not None and getattr(self, name) <= 0:
                raise ValueError(f"ForceGrindingReward: {name} must be > 0, got {getattr(self, name)!r}")

    def terms(
        self,
        normal_force_n: float,
        setpoint_n: float,
        contact: bool,
        removed_delta_m3: float,
        outside: bool,
    ) -> dict[str, float]:
        """The reward terms of one tick that did not diverge (floats, keys :data:`FORCE_REWARD_TERMS`).

        Args:
            normal_force_n: true normal contact force on the drum, N (positive pushing the drum up).
            setpoint_n: the episode's normal-force set-point, N.
            contact: the drum is engaged with the material.
            removed_delta_m3: material removed during the tick, m³.
            outside: the drum centre is outside the workspace box.
        """
        error = abs(float(normal_force_n) - float(setpoint_n)) if contact else abs(float(setpoint_n))
        scale = self.force_error_scale if self.force_error_scale is not None else max(abs(float(setpoint_n)), 1.0)
        scaled = min(error / scale, self.force_error_clip)
        excess = min(max(float(normal_force_n) - self.force_limit, 0.0) / self.force_limit, self.force_limit_clip)
        return {
            "reward_force_error": -self.force_error_weight * scaled,
            "reward_removal": self.removal_weight * max(float(removed_delta_m3), 0.0) * 1e6,
            "reward_force_limit": -self.force_limit_weight * excess,
            "reward_workspace": -self.workspace_weight if outside else 0.0,
            "reward_divergence": 0.0,
        }

    def diverged_terms(self) -> dict[str, float]:
        """The terms of the step on which the physics diverged: ``-divergence_penalty``, every other term 0."""
        return {**dict.fromkeys(FORCE_REWARD_TERMS, 0.0), "reward_divergence": -self.divergence_penalty}
