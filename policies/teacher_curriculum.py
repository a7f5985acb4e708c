"""A privileged-teacher curriculum for RL on a sensorless wrench observation (``fdn train-policy --teacher``).

PPO trained from scratch on the FDN estimate learns little more than PPO without any wrench, while the same
budget's sensor-trained policies, run on the FDN estimate, do nearly as well as on the sensor (README, "Sensorless
force control with RL"): the estimate carries the information, but a policy that starts from random actions
meets it where it is least reliable (far from the operator's cutting that the estimator was trained on) and learns
to ignore it. The curriculum starts the policy on the privileged sensor, which simulation has, and hands over to
the estimate as training goes on, so the policy that training ends with acts on the estimate alone — and is then
evaluated and deployed on it.

:class:`TeacherCurriculumSource` is one :class:`estimator.sources.WrenchSource` (the protocol every consumer uses)
made of two: per stream and per episode (at each ``reset``) it serves the teacher's mean with probability
``teacher_share``, else the student's. Which ``std`` goes with it is the ``std_mode`` setting (:data:`STD_MODES`):

* ``"student"`` — the student's in both cases, so the std channel keeps one distribution through the hand-over (a
  policy never sees which source it got);
* ``"drawn"`` — each episode's own source's (for a policy trained without the std channel,
  ``train_policy(wrench_std=False)``, which zeroes it anyway);
* ``"teacher"`` — the teacher's in its episodes and 0 in the student's: the convention of a policy trained on a
  deterministic teacher (the sensor: the prior std in its offset window, 0 after) and deployed on the student with
  ``wrench_std`` = 0 (``train_policy(student_std="zero")``; the deploy-time substitution of :mod:`policies.sb3`).

With ``"drawn"`` and ``"teacher"`` the student does no work in the teacher's episodes (its forecasts would be
discarded; a stream's next episode starts from its ``reset``), which makes the teacher phase of a hard hand-over run
at the teacher's speed.

The share is set from outside (:class:`TeacherShareSchedule`, an SB3 callback): 1 at the start, then either linearly
to 0 at ``until`` of the training steps (``schedule="linear"``) or 1 until ``until`` and 0 after
(``schedule="step"``: a hard hand-over, the teacher trains the policy alone for the first part). Draws are seeded:
the same seed gives the same episode assignment.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from policies._protocol import WrenchEstimate, make_source, stream_mask

#: which std a curriculum serves with the drawn mean (module docstring)
STD_MODES = ("student", "drawn", "teacher")

__all__ = ["SCHEDULES", "STD_MODES", "TeacherCurriculumSource", "TeacherShareSchedule", "find_curriculum_source",
           "teacher_share_at"]


class TeacherCurriculumSource:
    """Serve the ``teacher`` source's wrench in a share ``teacher_share`` of the episodes, else the ``student``'s.

    Args:
        n_streams: S.  horizons_s: H horizons, s (both sources get them).
        student: the source a policy is deployed on (a registered name, e.g. "fdn").
        teacher: the privileged source used early in training (e.g. "sensor").
        teacher_share: probability that a stream's next episode gets the teacher [1.0].
        seed: seed of the per-episode draws [0].
        static_s: offset window of both sources, s (None: their defaults).
        student_kwargs, teacher_kwargs: extra keyword arguments of each source (e.g. ``{"forecaster": DIR}``).
        std_mode: the std served: "student" (the student's in every episode) ["student"], "drawn" (each episode's
            source's) or "teacher" (the teacher's in its episodes, 0 in the student's); with "drawn" and "teacher" the
            student skips the teacher's episodes (module docstring).
    """

    privileged = True  # the teacher reads the F/T measurement

    def __init__(self, n_streams: int = 1, horizons_s: Sequence[float] = (0.1,), student: str = "fdn",
                 teacher: str = "sensor", teacher_share: float = 1.0, seed: int = 0, static_s: float | None = None,
                 student_kwargs: dict[str, Any] | None = None, teacher_kwargs: dict[str, Any] | None = None,
                 std_mode: str = "student") -> None:
        if student == teacher:
            raise ValueError(f"TeacherCurriculumSource: student and teacher are both {student!r}")
        if std_mode not in STD_MODES:
            raise ValueError(f"TeacherCurriculumSource: std_mode must be one of {STD_MODES}, got {std_mode!r}")
        common = {"n_streams": int(n_streams), "horizons_s": tuple(horizons_s)}
        if static_s is not None:
            common["static_s"] = float(static_s)
        self.student = make_source(student, **common, **dict(student_kwargs or {}))
        self.teacher = make_source(teacher, **common, **dict(teacher_kwargs or {}))
        self.n_streams = int(self.student.n_streams)
        self.horizons_s = tuple(self.student.horizons_s)
        self.teacher_share = float(teacher_share)
        self.std_mode = str(std_mode)
        self._rng = np.random.default_rng(seed)
        self.use_teacher = np.zeros(self.n_streams, dtype=bool)
        self._draw(np.ones(self.n_streams, dtype=bool))

    @property
    def teacher_share(self) -> float:
        """Probability that a stream's next episode is served by the teacher, in [0, 1]."""
        return self._share

    @teacher_share.setter
    def teacher_share(self, value: float) -> None:
        value = float(value)
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"TeacherCurriculumSource: teacher_share must be in [0, 1], got {value!r}")
        self._share = value

    @property
    def forecaster(self) -> Any:
        """The student's forecaster (what the wrappers check the env's actuation signal against)."""
        return getattr(self.student, "forecaster", None)

    def _draw(self, mask: np.ndarray) -> None:
        self.use_teacher[mask] = self._rng.random(int(mask.sum())) < self._share

    def reset(self, stream_ids: Any = None, **kwargs: Any) -> None:
        """Forget the selected streams in both sources and draw which one serves their next episode."""
        self.student.reset(stream_ids, **kwargs)
        self.teacher.reset(stream_ids, **kwargs)
        self._draw(stream_mask(stream_ids, self.n_streams, "TeacherCurriculumSource.reset"))

    def update(self, q: np.ndarray, u: np.ndarray, measurement: np.ndarray | None = None,
               stream_ids: Any = None) -> WrenchEstimate:
        """Both sources consume the sample (so either is warm when it is drawn); each stream gets its drawn source's
        mean, valid and warm flags, and the std of the ``std_mode`` setting; with "drawn" and "teacher" the student
        consumes only the rows of its own episodes (a teacher's episode never serves it)."""
        pick = self.use_teacher
        t = self.teacher.update(q, u, measurement, stream_ids=stream_ids)
        if self.std_mode == "student":
            s = self.student.update(q, u, measurement, stream_ids=stream_ids)
            std = np.array(s.std, copy=True)
        else:
            mine = stream_mask(stream_ids, self.n_streams, "TeacherCurriculumSource.update") & ~pick
            if not mine.any():  # every selected stream is the teacher's: nothing of the student's would be served
                return WrenchEstimate(mean=np.array(t.mean, copy=True), std=np.array(t.std, copy=True),
                                      valid=np.array(t.valid, copy=True), warm=np.array(t.warm, copy=True))
            s = self.student.update(q, u, measurement, stream_ids=mine)
            std = np.where(pick[:, None, None], t.std, s.std if self.std_mode == "drawn" else 0.0)
        return WrenchEstimate(mean=np.where(pick[:, None, None], t.mean, s.mean), std=std,
                              valid=np.where(pick, t.valid, s.valid), warm=np.where(pick, t.warm, s.warm))


def find_curriculum_source(venv: Any) -> TeacherCurriculumSource:
    """The :class:`TeacherCurriculumSource` behind a (VecNormalize-wrapped) ``VecWrenchObservation``."""
    v = venv
    while v is not None:
        source = getattr(v, "source", None)
        inner = getattr(source, "source", source)  # GuardedSource -> the source
        if isinstance(inner, TeacherCurriculumSource):
            return inner
        v = getattr(v, "venv", None)
    raise ValueError("no TeacherCurriculumSource in this vectorised env (was it built with a teacher?)")


#: how the teacher's share falls: "linear" (1 → 0 over the first ``until`` of the steps) or "step" (1, then 0)
SCHEDULES = ("linear", "step")


def teacher_share_at(steps_done: int, total_steps: int, until: float, schedule: str = "linear") -> float:
    """The teacher's share after ``steps_done`` of ``total_steps`` env steps: 1 at the start, then linearly to 0 at
    ``until · total_steps`` (``schedule="linear"``) or 1 up to it (``"step"``); 0 after (``until`` = 0: no
    teacher)."""
    if schedule not in SCHEDULES:
        raise ValueError(f"teacher_share_at: schedule must be one of {SCHEDULES}, got {schedule!r}")
    horizon = float(until) * float(total_steps)
    if horizon <= 0:
        return 0.0
    if schedule == "step":
        return 1.0 if float(steps_done) < horizon else 0.0
    return max(0.0, 1.0 - float(steps_done) / horizon)


def TeacherShareSchedule(source: TeacherCurriculumSource, total_steps: int, until: float,  # noqa: N802
                         schedule: str = "linear") -> Any:
    """SB3 callback setting ``source.teacher_share`` to :func:`teacher_share_at` after every step. Logged as
    ``curriculum/teacher_share``."""
    from stable_baselines3.common.callbacks import BaseCallback

    if not 0.0 <= until <= 1.0:
        raise ValueError(f"TeacherShareSchedule: until must be a fraction of the training in [0, 1], got {until!r}")
    teacher_share_at(0, total_steps, until, schedule)  # refuses an unknown schedule before training starts

    class _Schedule(BaseCallback):
        def _share(self) -> float:
            return teacher_share_at(self.num_timesteps, total_steps, until, schedule)

        def _on_training_start(self) -> None:
            source.teacher_share = self._share()

        def _on_step(self) -> bool:
            source.teacher_share = self._share()
            self.logger.record("curriculum/teacher_share", source.teacher_share)
            return True

    return _Schedule()
