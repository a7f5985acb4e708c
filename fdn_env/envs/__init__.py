"""Gymnasium envs: ``GrindingEnv`` (``fdn_env/Grinding-v0``, MuJoCo) and ``ReplayEnv`` (``fdn_env/GrindingReplay-v0``).

Both share the observation/action layout of :mod:`fdn_env.envs.spaces` and the reward of
:mod:`fdn_env.envs.reward`. The classes are imported lazily, so replaying never loads MuJoCo.
"""

from __future__ import annotations

from typing import Any

__all__ = ["GrindingEnv", "ReplayEnv"]


def __getattr__(name: str) -> Any:
    if name == "GrindingEnv":
        from fdn_env.envs.grinding_env import GrindingEnv

        return GrindingEnv
    if name == "ReplayEnv":
        from fdn_env.envs.replay_env import ReplayEnv

        return ReplayEnv
    raise AttributeError(f"module 'fdn_env.envs' has no attribute {name!r}")
