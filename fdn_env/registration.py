"""Gymnasium registration of the package's envs (called on ``import fdn_env``).

=============================  =========================================  ===========================
id                             entry point                                default kwargs
=============================  =========================================  ===========================
``fdn_env/Grinding-v0``        ``fdn_env.envs.grinding_env:GrindingEnv``  ``configs/env/grinding.yaml``
``fdn_env/GrindingReplay-v0``  ``fdn_env.envs.replay_env:ReplayEnv``      ``configs/env/replay.yaml``
``fdn_env/ForceGrinding-v0``   ``fdn_env.envs.force_grinding_env:...``   ``configs/env/force_grinding.yaml``
=============================  =========================================  ===========================

Each YAML file holds the env's constructor keywords plus ``max_episode_steps`` (the ``TimeLimit``; null for
none). ``gymnasium.make(id, **kwargs)`` merges ``kwargs`` over the YAML defaults.

Every id is registered through :func:`fdn_env.wrappers.make_env`, so ``gymnasium.make(id, wrench_source="fdn")``
(or ``"sensor"``, ``"delayed"``, ``"none"``; plus ``wrench_horizons_s``, ``wrench_flatten``,
``wrench_source_kwargs``) gives the env wrapped in :class:`fdn_env.wrappers.WrenchObservation`; without
``wrench_source`` it is the bare env.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium

from configs import load_yaml
from fdn_env.wrappers import make_env

__all__ = ["ENV_SPECS", "register_envs", "env_defaults"]

#: id -> (entry point, config file)
ENV_SPECS: dict[str, tuple[str, str]] = {
    "fdn_env/Grinding-v0": ("fdn_env.envs.grinding_env:GrindingEnv", "env/grinding.yaml"),
    "fdn_env/GrindingReplay-v0": ("fdn_env.envs.replay_env:ReplayEnv", "env/replay.yaml"),
    "fdn_env/ForceGrinding-v0": ("fdn_env.envs.force_grinding_env:ForceGrindingEnv", "env/force_grinding.yaml"),
}


def env_defaults(env_id: str) -> tuple[dict[str, Any], int | None]:
    """``(constructor kwargs, max_episode_steps)`` of ``env_id`` from its YAML config."""
    if env_id not in ENV_SPECS:
        raise KeyError(f"unknown env id {env_id!r}; have {sorted(ENV_SPECS)}")
    config = dict(load_yaml(ENV_SPECS[env_id][1]))
    max_steps = config.pop("max_episode_steps", None)
    return config, (int(max_steps) if max_steps is not None else None)


def register_envs() -> None:
    """Register every env of :data:`ENV_SPECS` with Gymnasium (idempotent: already registered ids are kept)."""
    for env_id, (entry_point, _) in ENV_SPECS.items():
        if env_id in gymnasium.registry:
            continue
        kwargs, max_steps = env_defaults(env_id)
        creator = functools.partial(make_env, entry_point)  # picklable (make_vec async workers)
        gymnasium.register(id=env_id, entry_point=creator, max_episode_steps=max_steps, kwargs=kwargs)
