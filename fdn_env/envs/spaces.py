"""Observation and action spaces shared by ``Grinding-v0`` (simulated) and ``GrindingReplay-v0`` (recorded).

Both envs build their observations with :class:`ObservationBuilder`, so a policy or an estimator wrapper sees the
same vector layout whether the data come from MuJoCo or from a file. The observation is proprioception and task
state only (no wrench), one float32 vector per 100 Hz tick:

====================  =====  ======  ==========================================================================
field                 size   unit    meaning
====================  =====  ======  ==========================================================================
``q``                 6      rad     joint positions J1..J6 (encoder readings)
``qvel``              6      rad/s   joint velocities J1..J6
``dp``                6      Pa      joint differential pressures J1..J6 (the actuation signal ``u``; J2–J4 load
                                     pressures with ``SimConfig.actuation_signal = "load"``)
``tool_position``     3      m       grinder drum centre in the base frame
``depth_error``       1      m       target depth minus current cut depth (> 0: not deep enough yet)
====================  =====  ======  ==========================================================================

Every field has finite physical bounds (:data:`OBSERVATION_BOUNDS`); values are clipped into them, so the
observation always lies in the space. ``OBSERVATION_SLICES`` gives each field's index range, e.g.
``obs[OBSERVATION_SLICES["dp"]]``.

Actions (both envs, ``action_mode``):

* ``"tool_velocity"`` (default): ``(2,)`` in [-1, 1] = the drum's commanded velocity along base x and z,
  scaled by ``max_tool_speed`` (m/s): ``v_xz = action * max_tool_speed``.
* ``"valve"``: ``(3,)`` in [-1, 1] = the normalised spool commands of the J2, J3, J4 servo valves.

Out-of-range actions are clipped to [-1, 1]; a NaN or infinite action raises ``ValueError``
(:func:`validate_action`).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from gymnasium import spaces

__all__ = [
    "ACTION_MODES",
    "INFO_KEYS",
    "N_JOINTS",
    "OBSERVATION_BOUNDS",
    "OBSERVATION_FIELDS",
    "OBSERVATION_SLICES",
    "ObservationBuilder",
    "make_action_space",
    "observation_names",
    "validate_action",
]

N_JOINTS: Final = 6

#: (field name, size, unit) in observation order
OBSERVATION_FIELDS: Final[tuple[tuple[str, int, str], ...]] = (
    ("q", N_JOINTS, "rad"),
    ("qvel", N_JOINTS, "rad/s"),
    ("dp", N_JOINTS, "Pa"),
    ("tool_position", 3, "m"),
    ("depth_error", 1, "m"),
)

#: symmetric finite bound per field (|value| <= bound); generous physical limits of the arm and the cell
OBSERVATION_BOUNDS: Final[dict[str, float]] = {
    "q": 2.0 * np.pi,  # rad, any joint angle within one turn either way
    "qvel": 10.0,  # rad/s, far above the hydraulic arm's joint speeds (< 1 rad/s)
    "dp": 5.0e7,  # Pa, 500 bar, twice a typical 25 MPa supply
    "tool_position": 5.0,  # m, the arm reaches about 1.6 m
    "depth_error": 1.0,  # m
}


def _slices() -> dict[str, slice]:
    out, start = {}, 0
    for name, size, _ in OBSERVATION_FIELDS:
        out[name] = slice(start, start + size)
        start += size
    return out


OBSERVATION_SLICES: Final[dict[str, slice]] = _slices()
OBSERVATION_SIZE: Final = sum(size for _, size, _ in OBSERVATION_FIELDS)

ACTION_MODES: Final = ("tool_velocity", "valve")

#: ``info`` keys that both envs return at every reset and step: ``t`` (s), ``wrench`` (6,) true/processed wrench
#: in the base frame (N, Nm), ``ft_raw`` (6,) raw F/T reading in the sensor frame, ``ft_base`` (6,) that reading
#: rotated into the base frame (forces and moments, not offset-free; the wrench sources' ``measurement``),
#: ``removed_volume`` (m³ since
#: reset), ``contact`` (bool), ``depth`` (m below the original surface), ``tool_position`` (3,) m, ``diverged``
#: (bool), ``session`` (str) and the reward terms of :mod:`fdn_env.envs.reward` (0 at reset). Grinding-v0 adds
#: ``valve_command``; GrindingReplay-v0 adds ``episode`` (name) and ``row``.
INFO_KEYS: Final = (
    "t",
    "wrench",
    "ft_raw",
    "ft_base",
    "removed_volume",
    "contact",
    "depth",
    "tool_position",
    "diverged",
    "session",
    "reward_removal",
    "reward_depth",
    "reward_force",
    "reward_workspace",
    "reward_divergence",
)


def observation_names() -> list[str]:
    """One name per observation index: ``q1..q6, qvel1..qvel6, dp1..dp6, tool_x, tool_y, tool_z, depth_error``."""
    names: list[str] = []
    for field, size, _ in OBSERVATION_FIELDS:
        if field == "tool_position":
            names += ["tool_x", "tool_y", "tool_z"]
        elif size == 1:
            names.append(field)
        else:
            names += [f"{field}{i + 1}" for i in range(size)]
    return names


class ObservationBuilder:
    """Builds fresh, bounded float32 observation vectors (see the module docstring for the layout)."""

    def __init__(self) -> None:
        high = np.concatenate([np.full(size, OBSERVATION_BOUNDS[name]) for name, size, _ in OBSERVATION_FIELDS])
        self.high = high.astype(np.float32)
        self.low = -self.high
        self.space = spaces.Box(low=self.low, high=self.high, dtype=np.float32)

    @property
    def size(self) -> int:
        """Length of the observation vector."""
        return OBSERVATION_SIZE

    def build(
        self, q: np.ndarray, qvel: np.ndarray, dp: np.ndarray, tool_position: np.ndarray, depth_error: float
    ) -> np.ndarray:
        """One observation (OBSERVATION_SIZE,) float32, a new array; non-finite entries become 0, all are clipped."""
        obs = np.empty(OBSERVATION_SIZE, dtype=np.float32)  # slice assignment rounds to float32 like astype
        obs[0:6] = q
        obs[6:12] = qvel
        obs[12:18] = dp
        obs[18:21] = tool_position
        obs[21] = depth_error
        if not math.isfinite(sum(obs.tolist())):
            np.nan_to_num(obs, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.minimum(obs, self.high, out=obs)
        np.maximum(obs, self.low, out=obs)
        return obs

    def build_batch(
        self, q: np.ndarray, qvel: np.ndarray, dp: np.ndarray, tool_position: np.ndarray, depth_error: np.ndarray
    ) -> np.ndarray:
        """Observations for a whole record: inputs (N, 6), (N, 6), (N, 6), (N, 3), (N,) -> (N, OBSERVATION_SIZE)."""
        n = q.shape[0]
        obs = np.empty((n, OBSERVATION_SIZE), dtype=np.float32)
        obs[:, 0:6] = q
        obs[:, 6:12] = qvel
        obs[:, 12:18] = dp
        obs[:, 18:21] = tool_position
        obs[:, 21] = depth_error
        return self._sanitise(obs)

    def _sanitise(self, obs: np.ndarray) -> np.ndarray:
        np.nan_to_num(obs, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.clip(obs, self.low, self.high, out=obs)
        return obs

    @staticmethod
    def split(obs: np.ndarray) -> dict[str, np.ndarray]:
        """Named views of an observation (or a batch, last axis = features): ``{"q": ..., "dp": ..., ...}``."""
        return {name: obs[..., sl] for name, sl in OBSERVATION_SLICES.items()}


def make_action_space(action_mode: str) -> spaces.Box:
    """The float32 Box in [-1, 1] for ``action_mode`` ("tool_velocity": (2,), "valve": (3,))."""
    if action_mode == "tool_velocity":
        shape = (2,)
    elif action_mode == "valve":
        shape = (3,)
    else:
        raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
    return spaces.Box(low=-1.0, high=1.0, shape=shape, dtype=np.float32)


def validate_action(action: object, space: spaces.Box) -> np.ndarray:
    """Return ``action`` as a float64 array clipped to ``space``.

    Raises:
        ValueError: the action has the wrong shape, or holds NaN or infinite values (the message shows it).
    """
    try:
        arr = np.array(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be numeric with shape {space.shape}, got {action!r}") from None
    if arr.shape != space.shape:
        if arr.size == int(np.prod(space.shape)):
            arr = arr.reshape(space.shape)
        else:
            raise ValueError(f"action must have shape {space.shape}, got shape {arr.shape}: {action!r}")
    values = arr.ravel().tolist()
    if not all(map(math.isfinite, values)):
        raise ValueError(f"action must be finite, got action={arr.tolist()!r}")
    np.minimum(arr, space.high, out=arr)
    np.maximum(arr, space.low, out=arr)
    return arr
