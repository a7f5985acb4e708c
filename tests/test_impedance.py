"""Admittance force controller (policies/impedance.py): direction, limits, slow-down on uncertainty/invalid
estimates, anti-windup, batching, refusal of bad parameters."""

from __future__ import annotations

import numpy as np
import pytest

from policies.impedance import ImpedanceController, ImpedanceGains, OpenLoopFeed

LIMIT = 300.0
VMAX = 0.008


def _ctrl(**kw) -> ImpedanceController:
    return ImpedanceController(force_limit=LIMIT, max_normal_speed=VMAX, force_filter_hz=0.0, **kw)


def _obs(force: float, setpoint: float = 150.0, std: float = 0.0, valid: bool = True, horizons: int = 1) -> dict:
    w = np.zeros((horizons, 6), dtype=np.float32)
    w[:, 2] = -force  # sensor convention: normal force on the drum = -w_z
    s = np.zeros((horizons, 6), dtype=np.float32)
    s[:, 2] = std
    return {"force_setpoint": np.array([setpoint], np.float32), "wrench_mean": w.reshape(-1),
            "wrench_std": s.reshape(-1), "wrench_valid": np.array([float(valid)], np.float32),
            "depth_error": np.array([0.0], np.float32)}


def test_pushes_in_below_setpoint_and_backs_off_above():
    c = _ctrl()
    a_low, _ = c.predict(_obs(50.0))
    c.reset()
    a_high, _ = c.predict(_obs(240.0))
    assert a_low.shape == (1,) and a_low.dtype == np.float32
    assert a_low[0] > 0 > a_high[0]


def test_force_guard_retracts_near_limit():
    c = _ctrl(limit_margin=0.85)
    a, _ = c.predict(_obs(0.9 * LIMIT, setpoint=200.0))
    assert a[0] < -0.1
    c.reset()
    a, _ = c.predict(_obs(0.8 * LIMIT, setpoint=200.0, std=30.0))  # 240 + 2·30 > 255: the std counts
    assert a[0] < 0
    assert c.last["guard"][0]


def test_slows_down_with_large_std_and_holds_when_invalid():
    c = _ctrl(std_ref=20.0)
    fast, _ = c.predict(_obs(0.0, std=5.0))
    c.reset()
    slow, _ = c.predict(_obs(0.0, std=80.0))
    c.reset()
    held, _ = c.predict(_obs(0.0, valid=False))
    assert fast[0] > slow[0] > 0 and slow[0] <= (20.0 / 80.0) * c.gains.max_speed / VMAX + 1e-6
    assert held[0] <= 0.0
    integral = c._integral.copy()
    for _ in range(50):
        c.predict(_obs(0.0, valid=False))
    np.testing.assert_array_equal(c._integral, integral)  # frozen while invalid


def test_velocity_limit_and_anti_windup():
    c = _ctrl(max_speed=0.004)
    for _ in range(2000):  # 20 s far below the set-point: saturated
        a, _ = c.predict(_obs(0.0))
    assert a[0] == pytest.approx(0.004 / VMAX, rel=1e-5)
    assert abs(c._integral[0]) <= 0.004 / c.gains.ki + 1e-9
    # once the force overshoots, the command reverses within a few ticks (no wound-up integral to unwind)
    actions = [c.predict(_obs(250.0))[0][0] for _ in range(20)]
    assert min(actions) < 0


def test_batched_observations_and_episode_start():
    c = _ctrl()
    obs = {k: np.stack([v, v]) for k, v in _obs(100.0).items()}
    obs["wrench_mean"][1, 2] = -200.0
    a, state = c.predict(obs, episode_start=np.array([True, True]))
    assert a.shape == (2, 1) and a[0, 0] > a[1, 0] and state is None


def test_reads_the_chosen_horizon():
    c = _ctrl(horizon_index=1)
    obs = _obs(100.0, horizons=2)
    obs["wrench_mean"][8] = -250.0  # horizon 1, fz
    a, _ = c.predict(obs)
    assert a[0] < 0


@pytest.mark.parametrize("bad", [{"kp": -1e-5}, {"ki": -1.0}, {"max_speed": 0.0}, {"kp": float("nan")},
                                 {"limit_margin": 1.5}, {"std_ref": -1.0}, {"kp": 0.0, "ki": 0.0},
                                 {"force_limit": -10.0}])
def test_bad_parameters_refused(bad):
    with pytest.raises(ValueError, match="ImpedanceGains"):
        ImpedanceController(**{"force_limit": LIMIT, "max_normal_speed": VMAX, **bad})


def test_non_finite_setpoint_refused():
    c = _ctrl()
    with pytest.raises(ValueError, match="force_setpoint must be finite"):
        c.predict(_obs(0.0, setpoint=float("nan")))


def test_missing_wrench_keys_named():
    c = _ctrl()
    with pytest.raises(KeyError, match="wrench_mean"):
        c.predict({"force_setpoint": np.array([100.0], np.float32)})


def test_from_config_and_env_limits():
    class Env:
        force_limit = 250.0
        max_normal_speed = 0.01
        dt = 0.01

    c = ImpedanceController.from_config(env=Env())
    assert c.gains.force_limit == 250.0 and c.gains.max_normal_speed == 0.01
    assert isinstance(c.gains, ImpedanceGains)


def test_open_loop_feed_goes_to_depth_and_holds():
    p = OpenLoopFeed(depth=1e-3, speed=1e-3, max_normal_speed=VMAX)
    a0, _ = p.predict({"depth_error": np.array([0.0], np.float32)})
    a1, _ = p.predict({"depth_error": np.array([-1e-3], np.float32)})
    assert a0[0] == pytest.approx(1e-3 / VMAX) and abs(a1[0]) < 1e-6
    with pytest.raises(ValueError, match="OpenLoopFeed"):
        OpenLoopFeed(depth=-1.0, max_normal_speed=VMAX)
