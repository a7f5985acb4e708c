"""Source settings that follow the env's J2–J4 pressure signal (``SimConfig.actuation_signal``).

With Δp transducers (the paper's, the default) the model observer must guess the chamber-pressure level
(``pressure_model="flow_balance"``) and is the biased source, so the fused filter's slowly varying bias state sits on
it and only half its reported std is noise about that bias. With the load pressure p_A − (A_B/A_A) p_B of two chamber
transducers the observer reads the cylinders' force directly (``pressure_model="load"``) and pins the level, so the
bias state belongs on the learned primary (``docs/dev/loop-bias-notes.md``, finding 6) and the observer's whole
reported std (:data:`policies.observer.LOAD_STD`) is noise: with half of it the fused filter's NIS/dof was 1.85 on
tuning seeds 100–102 of both sessions, with all of it 0.90. One function says so for every consumer: the closed-loop
harness and the SB3 observation wrappers.
"""

from __future__ import annotations

from typing import Any

__all__ = ["env_actuation_signal", "source_defaults", "with_actuation_signal"]


def env_actuation_signal(env_kwargs: dict[str, Any] | None) -> str:
    """The actuation signal ``gym.make`` overrides select: ``env_kwargs["sim_config"]["actuation_signal"]`` (a dict or
    a ``SimConfig``), ``"differential"`` when not given."""
    sim_config = dict(env_kwargs or {}).get("sim_config")
    if sim_config is None:
        return "differential"
    if isinstance(sim_config, dict):
        return str(sim_config.get("actuation_signal", "differential"))
    return str(getattr(sim_config, "actuation_signal", "differential"))


def with_actuation_signal(env_kwargs: dict[str, Any] | None, actuation_signal: str) -> dict[str, Any]:
    """A copy of ``env_kwargs`` whose ``sim_config`` (a dict or a ``SimConfig``) reports ``actuation_signal``; the
    default Δp adds nothing, so ``gym.make`` gets exactly the caller's overrides."""
    from dataclasses import is_dataclass, replace

    kwargs = dict(env_kwargs or {})
    if actuation_signal == "differential" and env_actuation_signal(kwargs) == "differential":
        return kwargs
    sim_config = kwargs.get("sim_config")
    if is_dataclass(sim_config):
        kwargs["sim_config"] = replace(sim_config, actuation_signal=actuation_signal)
    else:
        kwargs["sim_config"] = {**dict(sim_config or {}), "actuation_signal": actuation_signal}
    return kwargs


def source_defaults(name: str, actuation_signal: str) -> dict[str, Any]:
    """Keyword defaults of ``estimator.sources.make_source(name, ...)`` for an env reporting ``actuation_signal``:
    empty for Δp and for sources without a model observer; for the load pressure the observer's
    ``config={"pressure_model": "load"}`` and, for ``"fused"``, the observer's config and the filter's
    ``bias_state="primary"`` and ``observer_noise_std`` (the observer's reported std on fx, fz, my)."""
    if actuation_signal != "load":
        return {}
    if name == "observer":
        return {"config": {"pressure_model": "load"}}
    if name == "fused":
        from policies.observer import LOAD_STD, OBSERVED_COMPONENTS

        return {"observer_kwargs": {"config": {"pressure_model": "load"}},
                "config": {"bias_state": "primary",
                           "observer_noise_std": tuple(LOAD_STD[i] for i in OBSERVED_COMPONENTS)}}
    return {}
