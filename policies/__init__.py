"""Consumers of the estimated wrench: Kalman-fused impedance control, SB3 agents, closed-loop evaluation.

Importing ``policies`` registers three wrench sources with ``estimator.sources.register_source`` (their modules, which
need MuJoCo, are imported only when a source is built):

* ``"observer"`` — :class:`policies.observer.ObserverSource`, the model-based wrench observer (Δp + arm model);
* ``"fused"`` — :func:`policies.fusion.make_fused_source`, Kalman fusion of FDN (or any named primary) and the
  observer;
* ``"curriculum"`` — :class:`policies.teacher_curriculum.TeacherCurriculumSource`, a privileged teacher (the
  sensor) handing over to a student (FDN) during RL training (``fdn train-policy --teacher``).
"""

from __future__ import annotations

from typing import Any

from estimator.sources import register_source, source_names

__all__ = ["register_policy_sources"]


def _observer_source(**kwargs: Any) -> Any:
    from policies.observer import ObserverSource

    return ObserverSource(**kwargs)


def _fused_source(**kwargs: Any) -> Any:
    from policies.fusion import make_fused_source

    return make_fused_source(**kwargs)


def _curriculum_source(**kwargs: Any) -> Any:
    from policies.teacher_curriculum import TeacherCurriculumSource

    return TeacherCurriculumSource(**kwargs)


def register_policy_sources() -> None:
    """Register ``"observer"``, ``"fused"`` and ``"curriculum"`` (idempotent)."""
    names = source_names()
    if "observer" not in names:
        register_source("observer", _observer_source)
    if "fused" not in names:
        register_source("fused", _fused_source)
    if "curriculum" not in names:
        register_source("curriculum", _curriculum_source)


register_policy_sources()
