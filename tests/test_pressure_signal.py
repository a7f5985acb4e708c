"""policies.pressure_signal: the env's pressure signal read from gym.make overrides, set on them, and the settings it
implies for the model-observer sources."""

from __future__ import annotations

from fdn_env.sim import SimConfig
from policies.observer import LOAD_STD
from policies.pressure_signal import env_actuation_signal, source_defaults, with_actuation_signal


def test_the_signal_is_read_and_set_on_dict_and_simconfig_overrides():
    assert env_actuation_signal(None) == "differential" and env_actuation_signal({"session": "soft"}) == "differential"
    assert with_actuation_signal({"session": "soft"}, "differential") == {"session": "soft"}  # nothing added
    kw = with_actuation_signal({"sim_config": {"physics_dt": 5e-4}}, "load")
    assert kw == {"sim_config": {"physics_dt": 5e-4, "actuation_signal": "load"}} and env_actuation_signal(kw) == "load"
    kw = with_actuation_signal({"sim_config": SimConfig(physics_dt=5e-4)}, "load")
    assert kw["sim_config"].actuation_signal == "load" and kw["sim_config"].physics_dt == 5e-4
    assert env_actuation_signal(with_actuation_signal(kw, "differential")) == "differential"  # set back, not kept


def test_only_model_observer_sources_change_with_the_signal():
    for name in ("sensor", "delayed", "fdn", "observer", "fused"):
        assert source_defaults(name, "differential") == {}
    assert source_defaults("fdn", "load") == {}
    assert source_defaults("observer", "load") == {"config": {"pressure_model": "load"}}
    fused = source_defaults("fused", "load")
    assert fused["observer_kwargs"] == {"config": {"pressure_model": "load"}}
    assert fused["config"] == {"bias_state": "primary", "observer_noise_std": (LOAD_STD[0], LOAD_STD[2], LOAD_STD[4])}
