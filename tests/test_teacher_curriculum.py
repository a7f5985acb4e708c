"""The privileged-teacher curriculum (policies/teacher_curriculum.py): one wrench source made of two."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

import policies  # noqa: F401  (registers "curriculum")
from estimator.sources import PRIOR_STD, SensorSource, make_source
from policies.teacher_curriculum import TeacherCurriculumSource, teacher_share_at


def _feed(source, n_streams: int, ticks: int, rng: np.random.Generator, reference=None):
    """Feed ``ticks`` samples of random (q, u, measurement); returns the last estimates of source and reference."""
    for _ in range(ticks):
        q, u, m = rng.normal(size=(n_streams, 6)), rng.normal(size=(n_streams, 6)), rng.normal(size=(n_streams, 6))
        est = source.update(q, u, m)
        ref = None if reference is None else reference.update(q, u, m)
    return est, ref


def test_each_episode_gets_the_drawn_source_and_always_the_students_std():
    """Share 1: every stream serves the teacher's mean (equal to a sensor fed the same samples); share 0 after a
    reset of one stream: that stream serves the student's, the other keeps its teacher; the std is the student's in
    both cases, so a policy cannot tell which source it got."""
    rng = np.random.default_rng(0)
    src = TeacherCurriculumSource(2, (0.1,), student="none", teacher="sensor", teacher_share=1.0, static_s=0.05)
    est, ref = _feed(src, 2, 20, rng, SensorSource(2, (0.1,), static_s=0.05))
    np.testing.assert_array_equal(est.mean, ref.mean)
    assert est.valid.all() and est.warm.all()
    np.testing.assert_array_equal(est.std, np.broadcast_to(PRIOR_STD, (2, 1, 6)))  # the student's (NoneSource)
    src.teacher_share = 0.0
    src.reset([1])
    est, _ = _feed(src, 2, 20, rng)
    assert np.any(est.mean[0] != 0.0) and np.all(est.mean[1] == 0.0)  # teacher kept, student drawn
    assert est.valid.tolist() == [True, False]  # the student NoneSource is never valid
    np.testing.assert_array_equal(est.std[0], est.std[1])


def test_without_the_students_std_the_student_skips_the_teachers_episodes_and_serves_the_same_observation():
    """``std_mode`` "drawn" (a policy trained without ``wrench_std``) and "teacher" (the deploy convention): in the
    teacher's episodes the student makes no forecast and the std is the teacher's; the mean, valid and warm flags are
    those of the curriculum that feeds the student every sample, and after a hand-over (reset at share 0) the
    student's episode is the same in all three (to float32 rounding: the student's forecast batch then holds only
    its own streams). In the student's episode "drawn" serves the student's std, "teacher" a zero std."""
    def run(std_mode: str):
        rng = np.random.default_rng(5)
        src = TeacherCurriculumSource(2, (0.1,), student="fdn", teacher="sensor", teacher_share=1.0,
                                      static_s=0.2, std_mode=std_mode)
        static_phase, _ = _feed(src, 2, 5, rng)  # inside the sensor's 0.2 s offset window
        teacher_phase, _ = _feed(src, 2, 125, rng)
        forecasts = src.student.estimator.n_forecasts
        src.teacher_share = 0.0
        src.reset([0])  # stream 0 hands over, stream 1 finishes its teacher episode
        student_phase, _ = _feed(src, 2, 130, rng)
        return static_phase, teacher_phase, forecasts, student_phase

    (_, t_on, n_on, s_on) = run("student")
    for mode in ("drawn", "teacher"):
        static, t_off, n_off, s_off = run(mode)
        assert n_on > 0 and n_off == 0
        np.testing.assert_array_equal(t_on.mean, t_off.mean)
        np.testing.assert_allclose(s_on.mean, s_off.mean, rtol=1e-4)
        for a, b in ((t_on, t_off), (s_on, s_off)):
            np.testing.assert_array_equal(a.valid, b.valid)
            np.testing.assert_array_equal(a.warm, b.warm)
        assert t_off.valid.all() and s_off.valid[0]  # the student (FDN) is warm and valid in its own episode
        # the sensor's std: its prior in the offset window, 0 once it is over
        np.testing.assert_array_equal(static.std, np.broadcast_to(PRIOR_STD, (2, 1, 6)))
        np.testing.assert_array_equal(t_off.std, np.zeros((2, 1, 6)))
        np.testing.assert_array_equal(s_off.std[1], 0.0)
        if mode == "drawn":  # the student's own episode: its std
            np.testing.assert_allclose(s_off.std[0], s_on.std[0], rtol=1e-4)
        else:  # the deploy convention: the estimate's episodes get std 0
            np.testing.assert_array_equal(s_off.std[0], 0.0)
    assert np.all(s_on.std[1] > 0.0) and np.all(s_on.std[0] > 0.0)  # "student": FDN's std in every episode
    with pytest.raises(ValueError, match="std_mode"):
        TeacherCurriculumSource(1, (0.1,), student="none", teacher="sensor", std_mode="zero")


def test_the_draws_follow_the_share_and_the_seed():
    """Over many resets the served share matches teacher_share; the same seed gives the same assignment."""
    def assignments(seed: int) -> np.ndarray:
        src = TeacherCurriculumSource(4, (0.1,), student="none", teacher="sensor", teacher_share=0.3, seed=seed)
        picks = []
        for _ in range(500):
            src.reset()
            picks.append(src.use_teacher.copy())
        return np.array(picks)

    a = assignments(7)
    assert a.mean() == pytest.approx(0.3, abs=0.03)
    np.testing.assert_array_equal(a, assignments(7))
    assert not np.array_equal(a, assignments(8))


def test_share_schedule_and_bad_settings():
    """The share falls linearly from 1 to 0 at ``until`` of the steps and stays 0; bad values are refused."""
    assert [teacher_share_at(t, 1000, 0.5) for t in (0, 250, 500, 900)] == [1.0, 0.5, 0.0, 0.0]
    assert teacher_share_at(0, 1000, 0.0) == 0.0
    # the hard hand-over: the teacher alone up to `until`, the student alone after
    assert [teacher_share_at(t, 1000, 0.5, "step") for t in (0, 499, 500, 900)] == [1.0, 1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="schedule"):
        teacher_share_at(0, 1000, 0.5, "cosine")
    with pytest.raises(ValueError, match="teacher_share"):
        TeacherCurriculumSource(1, (0.1,), student="none", teacher="sensor", teacher_share=1.5)
    with pytest.raises(ValueError, match="both 'sensor'"):
        make_source("curriculum", n_streams=1, student="sensor", teacher="sensor")


def test_train_policy_with_a_teacher_records_it_and_evaluates_on_the_student(tmp_path):
    """fdn train-policy --obs fdn --teacher sensor: the run says so, its saved policy is evaluated on FDN alone."""
    from estimator.testing import tiny_fdn_checkpoint
    from policies.sb3 import evaluate_run, load_run, train_policy
    from tests.test_sb3_policies import SHORT_ENV, _tiny_conf

    kw = {"forecaster": str(tiny_fdn_checkpoint(tmp_path / "tiny", steps=5))}
    config = train_policy("ppo", "fdn", 128, 0, tmp_path / "run", env_kwargs=SHORT_ENV,
                          hyperparams_file=_tiny_conf(tmp_path), vec_env="dummy", eval_freq=10**9,
                          progress_bar=False, source_kwargs=kw, teacher="sensor", teacher_until=0.5)
    assert config.finished and (config.teacher, config.teacher_until) == ("sensor", 0.5)
    again = load_run(tmp_path / "run")
    assert (again.obs, again.teacher) == ("fdn", "sensor")
    rows = evaluate_run(tmp_path / "run", episodes=1, write=False)
    assert np.isfinite(rows[0]["return"])
    with pytest.raises(ValueError, match="teacher"):
        train_policy("ppo", "proprio", 128, 0, tmp_path / "bad", env_kwargs=SHORT_ENV, teacher="sensor",
                     hyperparams_file=_tiny_conf(tmp_path), vec_env="dummy", progress_bar=False)


def test_a_hard_hand_over_without_the_std_channel_is_recorded_and_its_policy_never_sees_a_std(tmp_path):
    """fdn train-policy --teacher sensor --teacher-schedule step --no-wrench-std: run.json says so, and the envs
    built for the run (training, evaluation, a deploy on another source) hold wrench_std at 0 while the mean is
    FDN's."""
    from stable_baselines3.common.vec_env import VecNormalize

    from estimator.testing import tiny_fdn_checkpoint
    from policies.sb3 import evaluate_run, load_run, make_vec_env, policy_vec_env, train_policy
    from tests.test_sb3_policies import SHORT_ENV, _tiny_conf

    kw = {"forecaster": str(tiny_fdn_checkpoint(tmp_path / "tiny", steps=5))}
    config = train_policy("ppo", "fdn", 128, 0, tmp_path / "run", env_kwargs=SHORT_ENV,
                          hyperparams_file=_tiny_conf(tmp_path), vec_env="dummy", eval_freq=10**9,
                          progress_bar=False, source_kwargs=kw, teacher="sensor", teacher_until=0.5,
                          teacher_schedule="step", wrench_std=False)
    again = load_run(tmp_path / "run")
    assert (again.teacher_schedule, again.wrench_std) == ("step", False) == (config.teacher_schedule,
                                                                             config.wrench_std)
    training = make_vec_env("fdn_env/ForceGrinding-v0", "fdn", 1, 0, SHORT_ENV, "dummy", source_kwargs=kw,
                            wrench_std=False)
    for venv in (training, policy_vec_env(tmp_path / "run"), policy_vec_env(tmp_path / "run", source="sensor")):
        try:  # the training env; the run's evaluation / closed-loop env; a deploy on the sensor
            venv.reset()
            for _ in range(40):
                raw, _, _, _ = venv.step(np.zeros((1, *venv.action_space.shape), dtype=np.float32))
                if isinstance(venv, VecNormalize):
                    raw = venv.get_original_obs()
                assert np.all(raw["wrench_std"] == 0.0)
            assert np.any(raw["wrench_mean"] != 0.0)
        finally:
            venv.close()
    rows = evaluate_run(tmp_path / "run", episodes=1, write=False)
    assert np.isfinite(rows[0]["return"])
    with pytest.raises(ValueError, match="schedule"):
        train_policy("ppo", "fdn", 128, 0, tmp_path / "bad", env_kwargs=SHORT_ENV, teacher="sensor",
                     teacher_schedule="cosine", hyperparams_file=_tiny_conf(tmp_path), vec_env="dummy",
                     progress_bar=False)
    with pytest.raises(ValueError, match="wrench_std"):
        train_policy("ppo", "proprio", 128, 0, tmp_path / "bad2", env_kwargs=SHORT_ENV, wrench_std=False,
                     hyperparams_file=_tiny_conf(tmp_path), vec_env="dummy", progress_bar=False)


def test_a_teacher_run_in_the_deploy_convention_sees_the_teachers_std_then_zero_and_fine_tunes_slower(tmp_path):
    """fdn train-policy --teacher sensor --student-std zero --handover-lr 0.1: run.json says so; the run is evaluated
    with wrench_std = 0 on FDN (the convention it was fine-tuned in); the saved model's learning rate is a tenth of
    the YAML's after the hand-over and the YAML's before; the settings that make no sense are refused."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from estimator.testing import tiny_fdn_checkpoint
    from policies.sb3 import HandoverLearningRate, load_run, policy_vec_env, train_policy
    from tests.test_sb3_policies import SHORT_ENV, _tiny_conf

    kw = {"forecaster": str(tiny_fdn_checkpoint(tmp_path / "tiny", steps=5))}
    conf = _tiny_conf(tmp_path)
    train_policy("ppo", "fdn", 128, 0, tmp_path / "run", env_kwargs=SHORT_ENV, hyperparams_file=conf,
                 vec_env="dummy", eval_freq=10**9, progress_bar=False, source_kwargs=kw, teacher="sensor",
                 teacher_until=0.5, teacher_schedule="step", student_std="zero", handover_lr=0.1)
    again = load_run(tmp_path / "run")
    assert (again.student_std, again.handover_lr, again.wrench_std) == ("zero", 0.1, True)
    model = PPO.load(str(tmp_path / "run" / "model.zip"), device="cpu")
    base = float(again.hyperparams.get("learning_rate", 3e-4))
    assert model.lr_schedule(0.9) == pytest.approx(base) and model.lr_schedule(0.4) == pytest.approx(0.1 * base)
    venv = policy_vec_env(tmp_path / "run")  # the run's own evaluation, on FDN
    try:
        venv.reset()
        for _ in range(40):
            venv.step(np.zeros((1, *venv.action_space.shape), dtype=np.float32))
            raw = venv.get_original_obs() if isinstance(venv, VecNormalize) else None
            assert raw is not None and np.all(raw["wrench_std"] == 0.0)
        assert np.any(raw["wrench_mean"] != 0.0)
    finally:
        venv.close()
    schedule = HandoverLearningRate(lambda p: 1e-3 * p, until=0.75, factor=0.5)  # a lin_ schedule, scaled after 3/4
    assert [schedule(p) for p in (1.0, 0.5, 0.25, 0.1)] == pytest.approx([1e-3, 5e-4, 1.25e-4, 5e-5])
    common = {"env_kwargs": SHORT_ENV, "hyperparams_file": conf, "vec_env": "dummy", "progress_bar": False}
    with pytest.raises(ValueError, match="needs a teacher"):
        train_policy("ppo", "fdn", 128, 0, tmp_path / "bad", student_std="zero", **common)
    with pytest.raises(ValueError, match="wrench_std"):
        train_policy("ppo", "fdn", 128, 0, tmp_path / "bad", teacher="sensor", student_std="zero", wrench_std=False,
                     **common)
    with pytest.raises(ValueError, match="student_std must be one of"):
        train_policy("ppo", "fdn", 128, 0, tmp_path / "bad", teacher="sensor", student_std="prior", **common)
    with pytest.raises(ValueError, match="handover_lr"):
        train_policy("ppo", "fdn", 128, 0, tmp_path / "bad", teacher="sensor", handover_lr=0.0, **common)
    with pytest.raises(ValueError, match="needs a teacher"):
        train_policy("ppo", "fdn", 128, 0, tmp_path / "bad", handover_lr=0.1, **common)
