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


def _plunge_on_a_cutting_plant(plunge_force, surface_z=0.12, radius=0.075, k_cut=None):
    """Run the approach and plunge against a synthetic block whose force is proportional to the sink rate.

    The plant's force is ``k_cut · |v_z|`` once the drum is below the surface (a plunge's chip per pick grows with
    the sink rate), with ``k_cut`` chosen so the plan's full plunge rate gives 3 × ``plunge_force`` (or 300 N).
    Returns the plan and the (t, force, v_z) samples of the plunge phase.
    """
    ov = {"pause_rate": 0.0, "jitter_cov": 0.0, "plunge_force": plunge_force}
    sp = sample_session("stiff", np.random.default_rng(5), ov)
    op = ScriptedOperator(sp, np.random.default_rng(0), surface_z=surface_z, drum_radius=radius)
    k_cut = 3.0 * (plunge_force or 100.0) / sp.plan.plunge_rate if k_cut is None else k_cut
    x, z = sp.plan.x_start, surface_z + radius + sp.plan.approach_gap
    t, force, rows = 0.0, 0.0, []
    while op.phase not in ("traverse", "done") and t < 600.0:
        v, _ = op.command(_obs(t, x, z, force=force))
        x, z, t = x + v[0] * 0.01, z + v[1] * 0.01, t + 0.01
        force = k_cut * max(-v[1], 0.0) if z < surface_z + radius else 0.0
        if op.phase == "plunge":
            rows.append((t, force, v[1]))
    return sp.plan, np.array(rows)


def test_force_paced_plunge_holds_its_set_point_and_a_free_plunge_does_not():
    plan, paced = _plunge_on_a_cutting_plant(100.0)
    assert plan.plunge_force == 100.0
    cutting = paced[paced[:, 0] > paced[0, 0] + 10.0]  # after the pacing has settled (1 s time constant)
    assert np.median(cutting[:, 1]) == pytest.approx(100.0, rel=0.1)
    assert np.median(-cutting[:, 2]) == pytest.approx(plan.plunge_rate / 3.0, rel=0.15)
    free_plan, free = _plunge_on_a_cutting_plant(None, k_cut=3.0 * 100.0 / plan.plunge_rate)
    assert free_plan.plunge_force is None  # the default: no pacing, the plan as before
    assert np.median(free[free[:, 1] > 0, 1]) == pytest.approx(300.0, rel=0.1)
    # reaching the same depth at a third of the speed takes about three times as long
    assert paced[-1, 0] - paced[0, 0] > 2.0 * (free[-1, 0] - free[0, 0])


def test_ramp_entry_sinks_while_feeding_and_keeps_the_planned_length():
    ov = {"pause_rate": 0.0, "jitter_cov": 0.0, "entry": "ramp", "d_x": 0.15, "d_z": 0.012, "plunge_rate": 0.2e-3}
    sp = sample_session("soft", np.random.default_rng(6), ov)
    op = ScriptedOperator(sp, np.random.default_rng(0), surface_z=0.12, drum_radius=0.075)
    x, z, t = sp.plan.x_start, 0.12 + 0.075 + sp.plan.approach_gap, 0.0
    at_depth_x = None
    while op.phase != "retract" and t < 1000.0:
        v, _ = op.command(_obs(t, x, z))
        x, z, t = x + v[0] * 0.01, z + v[1] * 0.01, t + 0.01
        if op.phase == "traverse" and at_depth_x is None:
            at_depth_x = x
    # the sink took d_z / plunge_rate at the feed, so the ramp covered that much of the traverse
    ramp = op.x_cut_start - at_depth_x
    assert ramp == pytest.approx(sp.plan.feed * sp.plan.d_z / sp.plan.plunge_rate, rel=0.1)
    assert op.x_cut_start - x == pytest.approx(0.15, abs=2e-3)  # the ramp counts towards d_x
    assert t == pytest.approx(sp.plan.nominal_duration_s() - sp.plan.retract_s - sp.plan.hold_end_s, rel=0.1)
    with pytest.raises(ValueError, match="entry"):
        sample_session("soft", np.random.default_rng(6), {"entry": "dive"})
    with pytest.raises(ValueError, match="plunge_force"):
        sample_session("soft", np.random.default_rng(6), {"plunge_force": -5.0})
