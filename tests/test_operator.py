"""Tests of the scripted operator (fdn_env.operator) and the session randomisation (fdn_env.sessions)."""

from __future__ import annotations

import numpy as np
import pytest

from fdn_env.dataset import simulate_episode
from fdn_env.operator import PHASES, ScriptedOperator
from fdn_env.sessions import MAX_PLAN_S, MIN_PLAN_S, OVERRIDE_KEYS, sample_session
from fdn_env.sim import SimStep


def _obs(t, x=1.0, z=0.2, force=0.0, pitch=0.0):
    return SimStep(
        t=t, q=np.zeros(6), dp=np.zeros(6), ft_raw=np.zeros(6), sensor_rotation=np.eye(3),
        sensor_position=np.zeros(3), wrench_true_base=np.array([force, 0, 0, 0, 0, 0.0]), contact=False,
        removed_volume=0.0, depth=0.0, tool_position=np.array([x, 0.0, z]), qvel=np.zeros(6), tool_pitch=pitch,
    )


def test_session_sampling_ranges():
    rng = np.random.default_rng(0)
    soft = [sample_session("soft", rng) for _ in range(100)]
    stiff = [sample_session("stiff", rng) for _ in range(100)]
    feed_soft = np.mean([s.plan.feed for s in soft])
    feed_stiff = np.mean([s.plan.feed for s in stiff])
    assert feed_soft == pytest.approx(1.5e-3, rel=0.1) and feed_stiff == pytest.approx(0.45e-3, rel=0.15)
    ratio = np.mean([s.material.strength_scale for s in stiff]) / np.mean([s.material.strength_scale for s in soft])
    assert 2.5 < ratio < 3.5
    for s in soft + stiff:
        assert 0.0105 <= s.plan.d_z <= 0.016 and 0.13 <= s.plan.d_x <= 0.24
        assert MIN_PLAN_S - 1e-6 <= s.plan.nominal_duration_s() <= MAX_PLAN_S + 1e-6
        assert s.plan.start == "above"


def test_overrides_and_errors():
    sp = sample_session("soft", np.random.default_rng(1), {"feed": 1e-3, "d_z": 0.012, "seconds": 20})
    assert sp.plan.feed == 1e-3 and sp.plan.d_z == 0.012 and sp.plan.start == "slot" and sp.plan.seconds == 20
    with pytest.raises(ValueError, match="unknown override"):
        sample_session("soft", np.random.default_rng(1), {"speed": 1})
    with pytest.raises(ValueError, match="session"):
        sample_session("hard", np.random.default_rng(1))
    assert "feed" in OVERRIDE_KEYS
    # the same generator state gives the same parameters
    a = sample_session("stiff", np.random.default_rng(7)).as_dict()
    b = sample_session("stiff", np.random.default_rng(7)).as_dict()
    assert a == b


def test_operator_phase_sequence_on_a_synthetic_plant():
    sp = sample_session("soft", np.random.default_rng(3), {"pause_rate": 0.0})
    op = ScriptedOperator(sp, np.random.default_rng(0), surface_z=0.12, drum_radius=0.075)
    x, z = sp.plan.x_start + 0.002, 0.12 + 0.075 + sp.plan.approach_gap
    t = 0.0
    seen = []
    while not op.done and t < 1000.0:
        v, pitch_rate = op.command(_obs(t, x, z))
        x += v[0] * 0.01
        z += v[1] * 0.01
        t += 0.01
        if not seen or seen[-1] != op.phase:
            seen.append(op.phase)
        if op.phase == "static":
            assert np.allclose(v, 0.0)
    assert seen == ["static", "approach", "plunge", "traverse", "retract", "hold", "done"]
    assert set(seen) <= set(PHASES)
    assert t == pytest.approx(sp.plan.nominal_duration_s(), rel=0.25)
    # it traversed d_x at about the feed
    assert x == pytest.approx(op.x_cut_start - sp.plan.d_x, abs=2e-3)


def test_force_reflex_backs_off():
    sp = sample_session("stiff", np.random.default_rng(4), {"seconds": 30, "pause_rate": 0.0, "force_limit": 300.0})
    op = ScriptedOperator(sp, np.random.default_rng(0), surface_z=0.12, drum_radius=0.075)
    t = 0.0
    while op.phase != "traverse":
        op.command(_obs(t))
        t += 0.01
    for _ in range(150):
        v, _ = op.command(_obs(t, force=0.0))
        t += 0.01
    assert v[0] < 0  # feeding in -x
    for _ in range(150):
        v, _ = op.command(_obs(t, force=900.0))
        t += 0.01
    assert v[0] > 0  # backed off


def test_short_episode_contact_starts_within_seconds_after_the_static_phase():
    for session in ("soft", "stiff"):
        ep = simulate_episode(5, session, seconds=12)
        assert ep.n_samples == 1200
        t1, t2 = ep.metadata["static_window_s"]
        contact = ep.extras["contact"]
        static = (ep.t >= t1) & (ep.t <= t2)
        assert not contact[static].any()
        first = ep.t[np.argmax(contact)]
        assert contact.any() and first - t2 < 3.0
        assert ep.metadata["phases"][0][0] == "static"
