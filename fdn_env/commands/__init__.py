"""`fdn` subcommands that belong to the environment side (simulate, dataset-stats, demo), and the simulator
options they share with the study scripts."""

from __future__ import annotations

__all__ = ["SIM_CONFIG_HELP", "sim_config_arg", "sim_overrides"]

#: ``--sim-config`` help text of every command that builds simulators
SIM_CONFIG_HELP = ("SimConfig fields to change in every simulator, a JSON object (e.g. "
                   "'{\"drum_position\": \"previous\"}')")


def sim_overrides(sim_config: str | None, actuation_signal: str = "differential") -> dict:
    """The ``SimConfig`` fields a command line changes: ``--sim-config``'s JSON object (checked) with the
    ``--actuation-signal`` flag's value when that is not the default Δp; ``{}`` for the default simulator.

    Raises:
        ValueError: bad JSON or field, or the two options name different signals.
    """
    from fdn_env.sim import SimConfig

    overrides = SimConfig.overrides_from_json(sim_config) if sim_config is not None else {}
    if actuation_signal != "differential":
        given = overrides.get("actuation_signal", actuation_signal)
        if given != actuation_signal:
            raise ValueError(f"its actuation_signal {given!r} contradicts --actuation-signal {actuation_signal}")
        overrides["actuation_signal"] = actuation_signal
    return overrides


def sim_config_arg(text: str) -> dict:
    """``argparse`` type of a ``--config`` / ``--sim-config`` option: the checked ``SimConfig`` overrides of
    :func:`sim_overrides`, a usage error naming the bad field otherwise."""
    import argparse

    try:
        return sim_overrides(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None

