"""The excavation task's reward, shared by ``Grinding-v0`` and ``GrindingReplay-v0``.

Per 100 Hz tick the reward is the sum of five terms, each reported in ``info`` under its key:

* ``reward_removal`` = ``removal_weight`` × material removed during the tick, in cm³ (≥ 0);
* ``reward_depth`` = −``depth_weight`` × |target depth − cut depth| in mm, only while the drum is in contact
  (keeps the cut along the target depth);
* ``reward_force`` = −``force_weight`` × max(0, |f| − ``force_limit``) / ``force_limit``, with |f| the norm of the
  true contact force (base frame, N);
* ``reward_workspace`` = −``workspace_weight`` while the drum centre is outside the workspace box;
* ``reward_divergence`` = −``divergence_penalty`` on the step where the physics diverges (the episode is then
  truncated with ``info["diverged"]``; every other term is 0 on that step), so a diverging action is never a way
  out of the other penalties.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["GrindingReward", "REWARD_TERMS"]

REWARD_TERMS = ("reward_removal", "reward_depth", "reward_force", "reward_workspace", "reward_divergence")


@dataclass(frozen=True)
class GrindingReward:
    """Reward weights and limits (defaults in brackets).

    Attributes:
        removal_weight: reward per cm³ of material removed [10.0].
        depth_weight: penalty per mm of depth error per tick in contact [0.01].
        force_limit: contact-force norm above which the force penalty starts, N [400.0].
        force_weight: penalty per unit of relative force excess per tick [1.0].
        workspace_weight: penalty per tick outside the workspace [1.0].
        divergence_penalty: penalty of the step on which the physics diverges [100.0].
    """

    removal_weight: float = 10.0
    depth_weight: float = 0.01
    force_limit: float = 400.0
    force_weight: float = 1.0
    workspace_weight: float = 1.0
    divergence_penalty: float = 100.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"reward parameter {name} must be finite and >= 0, got {value!r}")
        if self.force_limit <= 0:
            raise ValueError(f"reward parameter force_limit must be > 0, got {self.force_limit!r}")

    def terms(
        self, removed_delta_m3: float, depth_error_m: float, contact: bool, force_norm_n: float, outside: bool
    ) -> dict[str, float]:
        """The reward terms for one tick that did not diverge (see the module docstring)."""
        removal = self.removal_weight * max(float(removed_delta_m3), 0.0) * 1e6
        depth = -self.depth_weight * abs(float(depth_error_m)) * 1e3 if contact else 0.0
        excess = max(float(force_norm_n) - self.force_limit, 0.0) / self.force_limit
        force = -self.force_weight * excess
        workspace = -self.workspace_weight if outside else 0.0
        return {"reward_removal": removal, "reward_depth": depth, "reward_force": force, "reward_workspace": workspace,
                "reward_divergence": 0.0}

    def diverged_terms(self) -> dict[str, float]:
        """The terms of the step on which the physics diverged: ``-divergence_penalty``, every other term 0."""
        return {**dict.fromkeys(REWARD_TERMS, 0.0), "reward_divergence": -self.divergence_penalty}

    def terms_batch(
        self,
        removed_delta_m3: np.ndarray,
        depth_error_m: np.ndarray,
        contact: np.ndarray,
        force_norm_n: np.ndarray,
        outside: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """Vectorised :meth:`terms` over a record: every input (N,), every output (N,) float64."""
        removal = self.removal_weight * np.maximum(removed_delta_m3, 0.0) * 1e6
        depth = np.where(contact, -self.depth_weight * np.abs(depth_error_m) * 1e3, 0.0)
        force = -self.force_weight * np.maximum(force_norm_n - self.force_limit, 0.0) / self.force_limit
        workspace = np.where(outside, -self.workspace_weight, 0.0)
        return {
            "reward_removal": removal.astype(np.float64),
            "reward_depth": depth.astype(np.float64),
            "reward_force": force.astype(np.float64),
            "reward_workspace": workspace.astype(np.float64),
            "reward_divergence": np.zeros(workspace.shape, dtype=np.float64),
        }
