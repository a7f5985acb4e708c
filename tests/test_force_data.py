"""Force-task episode records (``policies.force_data``, ``fdn simulate-force``)."""

from __future__ import annotations

import numpy as np

from estimator.episodes import load_dataset
from estimator.signal import prepare_episode
from policies.force_data import simulate_force_episode


def test_force_episode_is_a_valid_deterministic_record_with_the_force_loop_in_it():
    a = simulate_force_episode(5, "soft", seconds=4.0)
    b = simulate_force_episode(5, "soft", seconds=4.0)
    a.validate(source="force-soft")
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.wrench_raw, b.wrench_raw)
    assert a.metadata["task"] == "force_grinding"
    static_end = a.metadata["static_window_s"][1]
    assert 0 < static_end < 1.0
    # the controller pushes the drum into the material: in contact with a positive normal force after the static phase
    after = a.t > static_end + 1.0
    fn = -a.extras["wrench_true_base"][after, 2]
    assert a.extras["contact"][after].mean() > 0.8 and np.median(fn) > 20.0
    x, w = prepare_episode(a)  # the estimator's pipeline takes it like any simulated episode
    assert x.shape[0] == w.shape[0] == len(a.t) and np.isfinite(x).all()


def test_simulate_force_cli_writes_a_dataset(tmp_path):
    from fdn_env.cli import main

    assert main(["simulate-force", "--out", str(tmp_path), "--episodes", "2", "--seconds", "2",
                 "--workers", "1", "--no-progress"]) == 0
    ds = load_dataset(tmp_path)
    assert sorted(e.metadata["name"] for e in ds) == ["force-soft-1", "force-stiff-1"]
