"""Model-based wrench observer (policies/observer.py): Jacobian map, recovery of a known wrench from consistent
Δp, the wrench-source protocol, degradation on bad input."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from estimator.sources import make_source
from fdn_env.arm_model import ArmGeometry, planar_inverse
from policies.observer import OBSERVED_COMPONENTS, ObserverConfig, ObserverSource, WrenchObserver


def _pose() -> np.ndarray:
    q2, q3, q4 = planar_inverse(ArmGeometry(), 0.9, 0.19, 0.0)
    return np.array([0.0, q2, q3, q4, 0.0, 0.0])


def _joint_torque_of_wrench(obs: WrenchObserver, q: np.ndarray, w_sensor: np.ndarray) -> np.ndarray:
    """τ_ext (J2–J4) of a sensor-convention wrench (the tool feels −w_sensor at the F/T origin), via mj_applyFT."""
    m, d = obs.model, obs.data
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    out = np.zeros(m.nv)
    mujoco.mj_applyFT(m, d, -w_sensor[:3], -w_sensor[3:], d.site_xpos[m.site("ft").id].copy(),
                      m.body("grinder").id, out)
    return out[1:4]


def test_jacobian_map_recovers_planar_wrench():
    obs = WrenchObserver(1)
    q = _pose()
    w = np.array([40.0, 0.0, -150.0, 0.0, 12.0, 0.0])
    tau = _joint_torque_of_wrench(obs, q, w)
    np.testing.assert_allclose(obs._tool_wrench(q, tau), w[list(OBSERVED_COMPONENTS)], atol=1e-9)


def _consistent_dp(obs: WrenchObserver, q: np.ndarray, w_sensor: np.ndarray, p_b: float) -> np.ndarray:
    """Δp (6,) that makes the nominal model hold pose q against gravity while the tool feels w_sensor."""
    gravity = obs._model_torque(q, np.zeros(6), np.zeros(6))[1:4]
    tau_act = gravity - _joint_torque_of_wrench(obs, q, w_sensor)  # M q̈ + c = τ_act + τ_ext, q̈ = q̇ = 0
    dp = np.zeros(6)
    for j, a in enumerate(obs.actuators):
        r = a.moment_arm(float(q[1 + j]))
        if a.kind == "rotary":
            dp[1 + j] = tau_act[j] / r
        else:
            dp[1 + j] = (tau_act[j] / r - (a.area_a - a.area_b) * p_b) / a.area_a
    return dp


def test_recovers_known_wrench_after_tare():
    cfg = ObserverConfig(pressure_model="constant", return_pressure=4.0e6, static_s=0.5)
    obs = WrenchObserver(1, cfg)
    q = _pose()
    w = np.array([-60.0, 0.0, 200.0, 0.0, -25.0, 0.0])
    # a pressure level different from the assumed one: the tare must absorb it
    dp0 = _consistent_dp(obs, q, np.zeros(6), 5.5e6)
    dp1 = _consistent_dp(obs, q, w, 5.5e6)
    outs = []
    for k in range(250):
        est, valid, warm = obs.update(q[None], (dp0 if k < 100 else dp1)[None])
        outs.append((est[0].copy(), bool(valid[0]), bool(warm[0])))
    assert not outs[10][2] and outs[60][2]  # warm once the 0.5 s tare is complete
    np.testing.assert_allclose(outs[99][0], 0.0, atol=1e-6)  # no contact: zero after the tare
    np.testing.assert_allclose(outs[-1][0][list(OBSERVED_COMPONENTS)], w[list(OBSERVED_COMPONENTS)], rtol=1e-3,
                               atol=0.5)
    assert np.all(outs[-1][0][[1, 3, 5]] == 0.0)  # unobservable components stay 0
    # lag: the step is not passed through instantaneously (filters), but within 0.3 s
    assert abs(outs[101][0][2] - w[2]) > 1.0
    assert abs(outs[130][0][2] - w[2]) < 0.1 * abs(w[2])


def test_source_protocol_and_nan_input():
    src = make_source("observer", n_streams=2, horizons_s=(0.1, 0.5), static_s=0.2)
    assert isinstance(src, ObserverSource)
    q = np.tile(_pose(), (2, 1))
    dp = np.tile(_consistent_dp(src.observer, q[0], np.zeros(6), 5e6), (2, 1))
    for _ in range(30):
        est = src.update(q, dp)
    assert est.mean.shape == (2, 2, 6) and est.std.shape == (2, 2, 6)
    assert est.valid.all() and est.warm.all()
    held = est.mean.copy()
    bad_q = q.copy()
    bad_q[1, 2] = np.nan
    est = src.update(bad_q, dp)
    assert est.valid.tolist() == [True, False]
    assert np.all(np.isfinite(est.mean)) and np.all(np.isfinite(est.std))
    np.testing.assert_allclose(est.mean[1], held[1])
    assert np.all(est.std[1] > est.std[0])  # inflated while invalid
    est = src.update(np.full((2, 6), np.nan), dp)  # all missing: held, finite
    assert not est.valid.any() and np.all(np.isfinite(est.mean))
    src.reset([0])
    est = src.update(q, dp)
    assert not est.warm[0] and est.warm[1]


@pytest.mark.parametrize("bad", [{"pressure_model": "magic"}, {"static_s": 0.0}, {"std": (1.0, 2.0)},
                                 {"cutoff_hz": float("nan")}, {"invalid_std_factor": 0.5}])
def test_bad_config_refused(bad):
    with pytest.raises(ValueError, match="ObserverConfig"):
        ObserverConfig(**bad)


def test_runs_on_simulated_grinding_with_finite_output():
    import gymnasium as gym

    import fdn_env  # noqa: F401

    env = gym.make("fdn_env/ForceGrinding-v0", episode_seconds=2.0)
    obs, info = env.reset(seed=1)
    src = ObserverSource(1, static_s=0.5)
    est = None
    done = False
    while not done:
        est = src.update(obs["q"][None].astype(float), obs["dp"][None].astype(float))
        obs, _, term, trunc, info = env.step(np.array([0.4], dtype=np.float32))
        done = term or trunc
    assert est is not None and est.valid[0] and np.all(np.isfinite(est.mean))


def test_the_observer_std_defaults_to_the_level_of_its_input_signal():
    from policies.observer import DEFAULT_STD, LOAD_STD

    assert ObserverConfig().std == DEFAULT_STD
    assert ObserverConfig(pressure_model="load").std == LOAD_STD
    assert ObserverConfig(pressure_model="load", std=(1.0,) * 6).std == (1.0,) * 6
    assert LOAD_STD[2] < DEFAULT_STD[2] / 2  # the measured level: Δp's dominant error was the pressure level


def test_an_observer_fed_the_other_pressure_signal_is_refused_by_the_env_check():
    """The observer models one signal (Δp or load pressure); wrapping it, alone or fused, on an env that reports the
    other is refused with the fix named, and the matching pressure model passes."""
    import gymnasium as gym

    import fdn_env  # noqa: F401
    import policies  # noqa: F401  (registers "observer" and "fused")
    from fdn_env.wrappers import check_u_kind

    load_env = gym.make("fdn_env/ForceGrinding-v0", sim_config={"actuation_signal": "load"})
    for source in (make_source("observer"), make_source("fused", primary="sensor")):
        with pytest.raises(ValueError, match="pressure_model='load'"):
            check_u_kind(load_env, source)
    check_u_kind(load_env, make_source("observer", config={"pressure_model": "load"}))
    load_model = {"config": {"pressure_model": "load"}}
    check_u_kind(load_env, make_source("fused", primary="sensor", observer_kwargs=load_model))
    with pytest.raises(ValueError, match="pressure_model='flow_balance'"):
        check_u_kind(gym.make("fdn_env/ForceGrinding-v0"), make_source("observer", config={"pressure_model": "load"}))
