"""Wrench-observation wrappers: a wrench source's estimate added to an env's observation (single and vectorised).

Three wrappers over one :mod:`estimator.sources` protocol, all giving the same observation for the same data:

* :class:`WrenchObservation` — a ``gymnasium.Wrapper`` for one env (controllers, evaluation, ``gym.make``);
* :class:`VecWrenchObservation` — an SB3 ``VecEnvWrapper``: one batched source call for all envs per step, an env's
  history cleared when its episode ends, ``infos[i]["terminal_observation"]`` rewritten with the estimate of the
  last step of the finished episode;
* :class:`VectorWrenchObservation` — the same for Gymnasium 1.x vector envs (``gym.make_vec``), for every
  autoreset mode (next-step, same-step with ``final_obs``, disabled with ``reset_mask``).

Observation: a ``gymnasium.spaces.Dict`` of the env's own fields plus

==================  ===========  ==========================================================================
key                 shape        meaning
==================  ===========  ==========================================================================
``wrench_mean``     (H, 6)       estimate of the base-frame wrench at ``t + horizons_s[h]``, N / Nm, clipped to
                                 ``±wrench_bound`` (default :data:`WRENCH_BOUND`)
``wrench_std``      (H, 6)       its predictive std, clipped to ``[0, wrench_bound]`` (0: deterministic source)
``wrench_valid``    (1,)         1.0 when the estimate is usable, 0.0 during the source's warm-up (FDN: the first
                                 L = 100 samples and the ``static_s`` = 3 s offset window of each episode; sensor:
                                 the offset window and the delay), on invalid input or a failed source
==================  ===========  ==========================================================================

A ``Box`` env with the ``Grinding-v0`` layout is split into its named fields (``q``, ``qvel``, ``dp``,
``tool_position``, ``depth_error``; :data:`fdn_env.envs.spaces.OBSERVATION_SLICES`), a ``Dict`` env (e.g.
``ForceGrinding-v0``) keeps its keys, any other ``Box`` becomes the key ``observation``. ``flatten=True`` returns
the flattened ``Box`` (``gymnasium.spaces.flatten_space`` order: keys sorted) for ``MlpPolicy``; otherwise use
``MultiInputPolicy`` (with ``VecNormalize(norm_obs_keys=...)``: Δp is ~1e6 Pa), which flattens each key (SB3's
``check_env`` notes that the (H, 6) entries are not 1-D; that is expected).

The offset window is the env's static phase where it has one (``static_seconds``: ForceGrinding-v0's 0.5 s hold);
``Grinding-v0`` has none — its episodes begin in the cut (contact start) and the agent acts from the first step —
so a named source averages its first 3 s, load included: for Grinding-v0 pass ``engage_seconds=0`` and a
``source_kwargs={"static_s": ...}`` that matches a still start, or prefer ForceGrinding-v0 where the estimate
matters.

Where (q, u, measurement) come from: an :class:`EnvAdapter`. The default reads ``q`` and ``dp`` (the actuation
signal u) from the observation and the raw base-frame F/T reading ``info["ft_base"]`` (used by privileged sources
only); for any other env pass ``adapter=EnvAdapter(q=..., u=..., measurement=...)`` with keys, index slices or
callables ``f(obs, info) -> array``.

The source never reaches the policy as NaN: it is wrapped in :class:`estimator.sources.GuardedSource` (a raising
or non-finite source gives ``wrench_valid`` 0 and a finite fallback). ``gym.make(<fdn_env id>, wrench_source=
"fdn" | "sensor" | "delayed" | "none", wrench_horizons_s=(0.1,), wrench_flatten=False, wrench_source_kwargs={...})``
gives a wrapped env directly (:func:`make_env`).
"""

from __future__ import annotations

import copy
import importlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from estimator.sources import GuardedSource, make_source

__all__ = [
    "WRENCH_BOUND",
    "check_u_kind",
    "WRENCH_KEYS",
    "EnvAdapter",
    "WrenchObservation",
    "VecWrenchObservation",
    "VectorWrenchObservation",
    "make_env",
    "wrench_observation_space",
]

#: (6,) default bound of ``wrench_mean``/``wrench_std``: 5 kN for forces, 2 kNm for torques (the simulated and the
#: recorded grinding wrench stay below 1 kN / 0.2 kNm)
WRENCH_BOUND = np.array([5000.0, 5000.0, 5000.0, 2000.0, 2000.0, 2000.0])
WRENCH_KEYS = ("wrench_mean", "wrench_std", "wrench_valid")

Getter = str | slice | Sequence[int] | Callable[[Any, dict], Any]


# ----------------------------------------------------------------------------------------------------------------
# adapter
# ----------------------------------------------------------------------------------------------------------------


def _grinding_layout(space: spaces.Space) -> dict[str, slice] | None:
    from fdn_env.envs.spaces import OBSERVATION_SIZE, OBSERVATION_SLICES

    if isinstance(space, spaces.Box) and space.shape == (OBSERVATION_SIZE,):
        return dict(OBSERVATION_SLICES)
    return None


class EnvAdapter:
    """How a wrapper reads ``(q, u, measurement)`` from an env's observation and info, and names its fields.

    Args:
        q: joint positions (rad): a key of a Dict observation or of ``fields``, an index slice / index list of a
            Box observation, or a callable ``f(obs, info) -> (n,)`` ["q"].
        u: actuation signal (Δp in Pa, or motor torque), same forms ["dp"].
        measurement: the raw F/T reading rotated into the base frame (N, Nm), not offset-free: an ``info`` key, a
            callable ``f(obs, info) -> (6,)``, or None (no measurement; privileged sources then report invalid)
            ["ft_base"].
        fields: for a Box observation, ``{name: slice}`` naming its parts in the wrapped Dict observation; None =
            the ``Grinding-v0`` layout for a (22,) Box, else ``{"observation": the whole vector}``.

    ``extract(obs, info)`` returns ``(q (n,), u (n,), measurement (6,) or None)``; ``extract_batch`` does the same for
    batched observations (leading env axis) and a list of infos.
    """

    def __init__(self, q: Getter = "q", u: Getter = "dp", measurement: str | Callable | None = "ft_base",
                 fields: Mapping[str, slice] | None = None) -> None:
        self.q, self.u, self.measurement = q, u, measurement
        self.fields = None if fields is None else dict(fields)

    # -- spaces -------------------------------------------------------------------------------------------------
    def bind(self, space: spaces.Space) -> EnvAdapter:
        """A copy of this adapter with ``fields`` resolved for ``space`` (the env's single observation space)."""
        bound = copy.copy(self)
        if isinstance(space, spaces.Dict):
            bound.fields = None
        elif isinstance(space, spaces.Box):
            if bound.fields is None:
                bound.fields = _grinding_layout(space) or {"observation": slice(0, int(np.prod(space.shape)))}
            if len(space.shape) != 1:
                raise ValueError(f"EnvAdapter: a Box observation must be 1-D to be split, got shape {space.shape}")
        else:
            raise TypeError(f"EnvAdapter: unsupported observation space {space} (need a Box or a Dict of Boxes)")
        return bound

    def split_space(self, space: spaces.Space) -> dict[str, spaces.Box]:
        """The env's own fields as named Boxes (bounds taken from ``space``)."""
        if isinstance(space, spaces.Dict):
            out = {}
            for key, sub in space.spaces.items():
                if not isinstance(sub, spaces.Box):
                    raise TypeError(f"EnvAdapter: Dict observation key {key!r} is {sub}; only Box entries are "
                                    "supported")
                if key in WRENCH_KEYS:
                    raise ValueError(f"EnvAdapter: the env already has an observation key {key!r}")
                out[key] = sub
            return out
        assert self.fields is not None, "call bind(space) first"
        return {name: spaces.Box(space.low[sl], space.high[sl], dtype=space.dtype) for name, sl in self.fields.items()}

    # -- values ---------------------------------------------------------------------------------------------------
    def split(self, obs: Any) -> dict[str, np.ndarray]:
        """The env's own fields of ``obs`` (single or batched) as new arrays."""
        if isinstance(obs, Mapping):
            return {k: np.array(v) for k, v in obs.items()}
        arr = np.asarray(obs)
        assert self.fields is not None, "call bind(space) first"
        return {name: np.array(arr[..., sl]) for name, sl in self.fields.items()}

    def _get(self, getter: Getter, obs: Any, info: Any, name: str) -> np.ndarray:
        if callable(getter):
            return np.asarray(getter(obs, info), dtype=np.float64)
        if isinstance(getter, str):
            if isinstance(obs, Mapping):
                if getter not in obs:
                    raise KeyError(f"EnvAdapter: observation has no key {getter!r} for {name}; keys {sorted(obs)}")
                return np.asarray(obs[getter], dtype=np.float64)
            if self.fields is None or getter not in self.fields:
                raise KeyError(f"EnvAdapter: no observation field {getter!r} for {name}; fields "
                               f"{sorted(self.fields or {})} (pass adapter=EnvAdapter({name}=<slice or callable>))")
            return np.asarray(obs, dtype=np.float64)[..., self.fields[getter]]
        return np.asarray(obs, dtype=np.float64)[..., getter]

    def extract(self, obs: Any, info: dict | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(q (n,), u (n,), measurement (6,) or None)`` of one observation and its info."""
        info = info or {}
        q = self._get(self.q, obs, info, "q")
        u = self._get(self.u, obs, info, "u")
        m = self.measurement
        if m is None:
            meas = None
        elif callable(m):
            meas = m(obs, info)
        else:
            meas = info.get(m)
        return q, u, None if meas is None else np.asarray(meas, dtype=np.float64).reshape(6)

    def extract_batch(self, obs: Any, infos: Sequence[dict] | None, n_envs: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched ``(q (N, n), u (N, n), measurement (N, 6))``; NaN rows where an env's info lacks the measurement."""
        infos = list(infos) if infos is not None else [{}] * n_envs
        if callable(self.q) or callable(self.u) or callable(self.measurement):
            rows = [self.extract(_row(obs, i), infos[i]) for i in range(n_envs)]
            q = np.stack([r[0] for r in rows])
            u = np.stack([r[1] for r in rows])
            meas = np.stack([np.full(6, np.nan) if r[2] is None else r[2] for r in rows])
            return q, u, meas
        q = self._get(self.q, obs, None, "q").reshape(n_envs, -1)
        u = self._get(self.u, obs, None, "u").reshape(n_envs, -1)
        meas = np.full((n_envs, 6), np.nan)
        if self.measurement is not None:
            for i, info in enumerate(infos):
                value = (info or {}).get(self.measurement)
                if value is not None:
                    meas[i] = np.asarray(value, dtype=np.float64).reshape(6)
        return q, u, meas


def _row(obs: Any, i: int) -> Any:
    if isinstance(obs, Mapping):
        return {k: v[i] for k, v in obs.items()}
    return obs[i]


# ----------------------------------------------------------------------------------------------------------------
# observation building (one code path for the single and the batched wrappers)
# ----------------------------------------------------------------------------------------------------------------


def wrench_observation_space(base: Mapping[str, spaces.Box], n_horizons: int,
                             wrench_bound: np.ndarray = WRENCH_BOUND) -> spaces.Dict:
    """The Dict space of a wrapped env: ``base`` fields plus ``wrench_mean``, ``wrench_std``, ``wrench_valid``."""
    bound = np.broadcast_to(np.asarray(wrench_bound, dtype=np.float32), (n_horizons, 6))
    entries = dict(base)
    entries["wrench_mean"] = spaces.Box(-bound, bound, dtype=np.float32)
    entries["wrench_std"] = spaces.Box(np.zeros_like(bound), bound, dtype=np.float32)
    entries["wrench_valid"] = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
    return spaces.Dict(entries)


class _Builder:
    """Turns batched env observations + a batched estimate into wrapped observations."""

    def __init__(self, adapter: EnvAdapter, single_space: spaces.Space, n_horizons: int, flatten: bool,
                 wrench_bound: np.ndarray | None) -> None:
        self.adapter = adapter.bind(single_space)
        bound = WRENCH_BOUND if wrench_bound is None else np.broadcast_to(np.asarray(wrench_bound, float), (6,))
        if not (np.isfinite(bound).all() and (bound > 0).all()):
            raise ValueError(f"wrench_bound must be finite and > 0, got {wrench_bound!r}")
        self.bound = np.asarray(bound, dtype=np.float32)
        self.dict_space = wrench_observation_space(self.adapter.split_space(single_space), n_horizons, self.bound)
        self.flatten = bool(flatten)
        self.space = spaces.flatten_space(self.dict_space) if flatten else self.dict_space
        self.keys = list(self.dict_space.spaces)

    def build(self, obs: Any, mean: np.ndarray, std: np.ndarray, valid: np.ndarray) -> Any:
        """Batched observations (leading axis N) -> dict of (N, ...) float32 arrays, or (N, D) when flattening."""
        out: dict[str, np.ndarray] = {}
        for key, value in self.adapter.split(obs).items():
            sub = self.dict_space[key]
            out[key] = np.asarray(value, dtype=sub.dtype)
        n = mean.shape[0]
        out["wrench_mean"] = np.clip(mean, -self.bound, self.bound).astype(np.float32)
        out["wrench_std"] = np.clip(std, 0.0, self.bound).astype(np.float32)
        out["wrench_valid"] = np.asarray(valid, dtype=np.float32).reshape(n, 1)
        if self.flatten:
            return np.concatenate([out[k].reshape(n, -1).astype(np.float32) for k in self.keys], axis=1)
        return {k: out[k] for k in self.keys}


def _static_seconds(env: Any) -> float | None:
    """The env's initial static phase, s (``static_seconds`` of the unwrapped env, e.g. ForceGrinding-v0), or None."""
    base = getattr(env, "unwrapped", env)
    value = getattr(base, "static_seconds", None)
    if value is None and hasattr(env, "get_attr"):  # SB3 VecEnv
        try:
            value = env.get_attr("static_seconds", indices=[0])[0]
        except Exception:  # an env without the attribute (or a vector API without indices)
            value = None
    return None if value is None else float(value)


#: named sources whose offset/tare window is ``static_s`` (the wrappers default it to the env's static phase)
_STATIC_AWARE = frozenset({"fdn", "sensor", "delayed", "observer", "fused"})


def _make_source(source: Any, n_streams: int, horizons_s: Sequence[float], source_kwargs: Mapping | None,
                 static_s: float | None = None) -> GuardedSource:
    """A guarded source; a named source gets ``static_s`` (the env's static phase) unless the caller set it, so its
    offset window never reaches into the env's contact phase."""
    if isinstance(source, str):
        kwargs = dict(source_kwargs or {})
        if static_s is not None and "static_s" not in kwargs and source in _STATIC_AWARE:
            kwargs["static_s"] = static_s
        built = make_source(source, n_streams=n_streams, horizons_s=tuple(horizons_s), **kwargs)
    else:
        if source_kwargs:
            raise ValueError("source_kwargs is only used when source is a name")
        built = source
        if int(built.n_streams) != n_streams:
            raise ValueError(f"the source has n_streams={built.n_streams}, the env needs {n_streams}")
    return GuardedSource(built)


def check_u_kind(env: Any, source: Any) -> None:
    """A learned source must be fed the actuation signal it was trained on: compare the env's ``u_kind`` (Δp or
    load pressure; envs without one are not checked) with the forecaster's (also the primary of a fused source)."""
    base = getattr(env, "unwrapped", env)
    env_kind = getattr(base, "u_kind", None)
    if env_kind is None and hasattr(env, "get_attr"):  # SB3 VecEnv
        try:
            env_kind = env.get_attr("u_kind", indices=[0])[0]
        except Exception:  # no such attribute
            env_kind = None
    inner = getattr(source, "source", source)  # a GuardedSource or the source itself
    learned = getattr(inner, "forecaster", None) or getattr(getattr(inner, "primary", None), "forecaster", None)
    kind = getattr(learned, "u_kind", None)
    if env_kind is not None and kind is not None and env_kind != kind:
        raise ValueError(f"the wrench source's estimator was trained on u_kind {kind!r}, but the env's dp "
                         f"observation is {env_kind!r}; train it on episodes of that signal (fdn simulate "
                         "--actuation-signal) or set the env's sim_config actuation_signal to match")
    # a model observer (alone or inside a fused source) must model the same signal
    observer = getattr(inner, "observer", None)  # the fused source's observer source
    okind = getattr(observer if hasattr(observer, "u_kind") else inner, "u_kind", None)
    if env_kind is not None and isinstance(okind, str) and env_kind != okind:
        raise ValueError(f"the wrench source's observer models u_kind {okind!r}, but the env's dp observation is "
                         f"{env_kind!r}; give it ObserverConfig(pressure_model="
                         f"{'load' if env_kind == 'load_pressure_pa' else 'flow_balance'!r})")


def _require_measurement(source: GuardedSource, meas: np.ndarray | None, adapter: EnvAdapter) -> None:
    if source.privileged and (meas is None or not np.isfinite(meas).any()):
        raise ValueError(
            f"wrench source {type(source.source).__name__} reads the F/T measurement, but the env provides none "
            f"(adapter measurement={adapter.measurement!r} is missing from info); pass adapter=EnvAdapter("
            "measurement=...)"
        )


# ----------------------------------------------------------------------------------------------------------------
# single env
# ----------------------------------------------------------------------------------------------------------------


class WrenchObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds a wrench source's estimate (``wrench_mean``, ``wrench_std``, ``wrench_valid``) to one env's observation.

    Args:
        env: the env (``Grinding-v0``, ``ForceGrinding-v0``, ``GrindingReplay-v0``, or any env via ``adapter``).
        source: a source name (:func:`estimator.sources.make_source`: "fdn", "sensor", "delayed", "none", ...) or a
            :class:`estimator.sources.WrenchSource` with one stream.
        horizons_s: H forecast horizons in s for a named source [(0.1,)].
        flatten: return the flattened Box instead of the Dict [False].
        adapter: :class:`EnvAdapter` (default: ``q``/``dp`` of the observation and ``info["ft_base"]``).
        source_kwargs: keywords for a named source (e.g. ``{"forecaster": "runs/fdn/checkpoints/E5",
            "refresh_period": 10}``, ``{"noise_std": 5.0, "seed": 0}``).
        wrench_bound: (6,) or scalar bound of the wrench entries, N / Nm [:data:`WRENCH_BOUND`].

    ``reset(seed=k)`` also reseeds the source (a noisy sensor's noise), so equal seeds give equal observations. The
    source's state is part of the wrapper: it is copied by ``copy.deepcopy`` and ``pickle``.
    """

    def __init__(self, env: gym.Env, source: Any = "fdn", horizons_s: Sequence[float] = (0.1,), flatten: bool = False,
                 adapter: EnvAdapter | None = None, source_kwargs: Mapping | None = None,
                 wrench_bound: Any = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, source=source if isinstance(source, str) else None,
                                                 horizons_s=tuple(horizons_s), flatten=flatten,
                                                 source_kwargs=dict(source_kwargs or {}))
        gym.Wrapper.__init__(self, env)
        self.source = _make_source(source, 1, horizons_s, source_kwargs, _static_seconds(env))
        check_u_kind(env, self.source)
        self.horizons_s = self.source.horizons_s
        self._builder = _Builder(adapter or EnvAdapter(), env.observation_space, len(self.horizons_s), flatten,
                                 wrench_bound)
        self.adapter = self._builder.adapter
        self.observation_space = self._builder.space
        self._checked = False
        self._hide_spec = False  # True when made by make_env: the env spec's kwargs already say how to wrap

    @property
    def spec(self):  # noqa: D102 - see gymnasium.Wrapper.spec
        if self._hide_spec:
            return self.env.spec
        return super().spec

    def _observe(self, obs: Any, info: dict) -> Any:
        q, u, meas = self.adapter.extract(obs, info)
        if not self._checked:
            _require_measurement(self.source, meas, self.adapter)
            self._checked = True
        est = self.source.update(q[None], u[None], None if meas is None else meas[None])
        batched = self._builder.build(_batch1(obs), est.mean, est.std, est.valid)
        return batched[0] if self._builder.flatten else {k: v[0] for k, v in batched.items()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env and the source (reseeded with ``seed``); returns the wrapped ``(obs, info)``."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.source.reset(seed=seed)
        return self._observe(obs, info), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observe(obs, info), reward, terminated, truncated, info


def _batch1(obs: Any) -> Any:
    if isinstance(obs, Mapping):
        return {k: np.asarray(v)[None] for k, v in obs.items()}
    return np.asarray(obs)[None]


# ----------------------------------------------------------------------------------------------------------------
# SB3 VecEnv
# ----------------------------------------------------------------------------------------------------------------


def _vec_env_wrapper_base() -> type:
    from stable_baselines3.common.vec_env import VecEnvWrapper

    return VecEnvWrapper


class VecWrenchObservation(_vec_env_wrapper_base()):
    """SB3 ``VecEnvWrapper`` twin of :class:`WrenchObservation`: one batched source call per step for all envs.

    When env ``i`` finishes (``dones[i]``), the source first consumes the last observation of the episode
    (``infos[i]["terminal_observation"]``, rewritten into the wrapped form, so PPO/SAC bootstrap on consistent
    values), then stream ``i`` is reset and consumes the new episode's first observation (the returned ``obs[i]``,
    measurement from ``venv.reset_infos[i]``). ``seed(k)`` seeds env ``i`` with ``k + i`` (SB3) and the source's
    stream ``i`` alike, so observations equal those of ``WrenchObservation`` envs reset with the same seeds.

    Args:
        venv: the vectorised env (``DummyVecEnv``/``SubprocVecEnv`` of fdn_env envs or any env via ``adapter``).
        source, horizons_s, flatten, adapter, source_kwargs, wrench_bound: as :class:`WrenchObservation`;
            a source instance must have ``venv.num_envs`` streams (e.g. ``FDNSource(..., n_streams=8,
            refresh_period=10, stagger=True)``).
    """

    def __init__(self, venv: Any, source: Any = "fdn", horizons_s: Sequence[float] = (0.1,), flatten: bool = False,
                 adapter: EnvAdapter | None = None, source_kwargs: Mapping | None = None,
                 wrench_bound: Any = None) -> None:
        source_obj = _make_source(source, venv.num_envs, horizons_s, source_kwargs, _static_seconds(venv))
        check_u_kind(venv, source_obj)
        builder = _Builder(adapter or EnvAdapter(), venv.observation_space, len(source_obj.horizons_s), flatten,
                           wrench_bound)
        super().__init__(venv, observation_space=builder.space)
        self.source = source_obj
        self.horizons_s = source_obj.horizons_s
        self._builder = builder
        self.adapter = builder.adapter
        self._seeds: list[int] | None = None
        self._checked = False

    def seed(self, seed: int | None = None):
        self._seeds = None if seed is None else [int(seed) + i for i in range(self.num_envs)]
        return self.venv.seed(seed)

    def _update(self, obs: Any, infos: Sequence[dict], stream_ids: Any = None):
        q, u, meas = self.adapter.extract_batch(obs, infos, self.num_envs)
        if not self._checked:
            _require_measurement(self.source, meas, self.adapter)
            self._checked = True
        return self.source.update(q, u, meas, stream_ids=stream_ids)

    def reset(self):
        obs = self.venv.reset()
        self.reset_infos = list(getattr(self.venv, "reset_infos", [{}] * self.num_envs))
        self.source.reset(seed=self._seeds)
        self._seeds = None
        est = self._update(obs, self.reset_infos)
        return self._builder.build(obs, est.mean, est.std, est.valid)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        done = np.asarray(dones, dtype=bool)
        if not done.any():
            est = self._update(obs, infos)
            return self._builder.build(obs, est.mean, est.std, est.valid), rewards, dones, infos
        last = _replace_rows(obs, {int(i): infos[i]["terminal_observation"] for i in np.flatnonzero(done)})
        est = self._update(last, infos)
        terminal = self._builder.build(last, est.mean, est.std, est.valid)
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = _row(terminal, int(i))
        self.reset_infos = list(getattr(self.venv, "reset_infos", [{}] * self.num_envs))
        self.source.reset(done)
        first = self._update(obs, self.reset_infos, stream_ids=done)
        mean, std, valid = est.mean.copy(), est.std.copy(), est.valid.copy()
        mean[done], std[done], valid[done] = first.mean[done], first.std[done], first.valid[done]
        return self._builder.build(obs, mean, std, valid), rewards, dones, infos


def _replace_rows(obs: Any, rows: Mapping[int, Any]) -> Any:
    """A copy of batched ``obs`` with row ``i`` replaced by ``rows[i]`` (single observations)."""
    if isinstance(obs, Mapping):
        out = {k: np.array(v) for k, v in obs.items()}
        for i, value in rows.items():
            for k in out:
                out[k][i] = value[k]
        return out
    out = np.array(obs)
    for i, value in rows.items():
        out[i] = value
    return out


# ----------------------------------------------------------------------------------------------------------------
# Gymnasium vector env
# ----------------------------------------------------------------------------------------------------------------


def _info_rows(info: Mapping[str, Any], n_envs: int, key: str | None) -> list[dict]:
    """Per-env ``{key: value}`` dicts from a Gymnasium vector info dict (``info[key]`` with mask ``info["_key"]``)."""
    rows: list[dict] = [{} for _ in range(n_envs)]
    if key is None or not isinstance(key, str) or key not in info:
        return rows
    values, mask = info[key], info.get(f"_{key}", np.ones(n_envs, dtype=bool))
    for i in range(n_envs):
        if mask[i]:
            rows[i][key] = values[i]
    return rows


class VectorWrenchObservation(gym.vector.VectorWrapper):
    """Gymnasium 1.x vector twin of :class:`WrenchObservation` (``gym.make_vec(...)`` then this wrapper).

    One batched source call per step. Autoreset modes (``env.metadata["autoreset_mode"]``): NEXT_STEP (default) —
    the step after an episode ends returns the reset observation, the stream is reset first; SAME_STEP —
    ``info["final_obs"]`` is rewritten with the estimate of the last step (measurement from
    ``info["final_info"]``) and the stream restarts from the returned reset observation; DISABLED —
    ``reset(options={"reset_mask": m})`` resets the masked envs and streams only. ``reset(seed=k)`` seeds env
    ``i`` and stream ``i`` with ``k + i``.

    Args: as :class:`VecWrenchObservation` (``env`` is a ``gymnasium.vector.VectorEnv``; the adapter's
    measurement must be an ``info`` key here).
    """

    def __init__(self, env: gym.vector.VectorEnv, source: Any = "fdn", horizons_s: Sequence[float] = (0.1,),
                 flatten: bool = False, adapter: EnvAdapter | None = None, source_kwargs: Mapping | None = None,
                 wrench_bound: Any = None) -> None:
        super().__init__(env)
        first = getattr(env, "envs", [env])[0] if hasattr(env, "envs") else env
        self.source = _make_source(source, env.num_envs, horizons_s, source_kwargs, _static_seconds(first))
        check_u_kind(first, self.source)
        self.horizons_s = self.source.horizons_s
        self._builder = _Builder(adapter or EnvAdapter(), env.single_observation_space, len(self.horizons_s),
                                 flatten, wrench_bound)
        self.adapter = self._builder.adapter
        self.single_observation_space = self._builder.space
        self.observation_space = gym.vector.utils.batch_space(self._builder.space, env.num_envs)
        mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        self.autoreset_mode = gym.vector.AutoresetMode(mode)
        self._needs_reset = np.zeros(env.num_envs, dtype=bool)
        self._checked = False

    def _update(self, obs: Any, info: Mapping[str, Any], stream_ids: Any = None):
        key = self.adapter.measurement if isinstance(self.adapter.measurement, str) else None
        q, u, meas = self.adapter.extract_batch(obs, _info_rows(info, self.num_envs, key), self.num_envs)
        if not self._checked:
            _require_measurement(self.source, meas, self.adapter)
            self._checked = True
        return self.source.update(q, u, meas, stream_ids=stream_ids)

    def _seeds(self, seed: int | Sequence[int] | None) -> list[int] | None:
        if seed is None:
            return None
        if np.ndim(seed) == 0:
            return [int(seed) + i for i in range(self.num_envs)]
        return [int(s) for s in seed]

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        mask = None if options is None else options.get("reset_mask")
        seeds = self._seeds(seed)
        if mask is None:
            self.source.reset(seed=seeds)
            self._needs_reset[:] = False
            est = self._update(obs, info)
        else:
            mask = np.asarray(mask, dtype=bool)
            self.source.reset(mask, seed=None if seeds is None else [s for s, m in zip(seeds, mask, strict=True)
                                                                     if m])
            self._needs_reset[mask] = False
            est = self._update(obs, info, stream_ids=mask)
        return self._builder.build(obs, est.mean, est.std, est.valid), info

    def step(self, actions: Any):
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        if self.autoreset_mode == gym.vector.AutoresetMode.NEXT_STEP:
            if self._needs_reset.any():
                self.source.reset(self._needs_reset)
            est = self._update(obs, info)
            self._needs_reset = done.copy()
            return self._builder.build(obs, est.mean, est.std, est.valid), rewards, terminated, truncated, info
        if self.autoreset_mode == gym.vector.AutoresetMode.SAME_STEP and done.any():
            final_obs, final_info = info["final_obs"], info.get("final_info", {})
            idx = np.flatnonzero(done)
            last = _replace_rows(obs, {int(i): final_obs[i] for i in idx})
            merged = dict(info)
            key = self.adapter.measurement
            if isinstance(key, str) and key in final_info:
                values = np.array(info.get(key, final_info[key]))
                mask = np.array(info.get(f"_{key}", np.zeros(self.num_envs, bool)))
                values[idx] = np.asarray(final_info[key])[idx]
                mask[idx] = True
                merged[key], merged[f"_{key}"] = values, mask
            est = self._update(last, merged)
            terminal = self._builder.build(last, est.mean, est.std, est.valid)
            new_final = np.array(final_obs, dtype=object)
            for i in idx:
                new_final[i] = _row(terminal, int(i))
            info["final_obs"] = new_final
            self.source.reset(done)
            first = self._update(obs, info, stream_ids=done)
            mean, std, valid = est.mean.copy(), est.std.copy(), est.valid.copy()
            mean[done], std[done], valid[done] = first.mean[done], first.std[done], first.valid[done]
            return self._builder.build(obs, mean, std, valid), rewards, terminated, truncated, info
        est = self._update(obs, info)
        return self._builder.build(obs, est.mean, est.std, est.valid), rewards, terminated, truncated, info


# ----------------------------------------------------------------------------------------------------------------
# registration entry point
# ----------------------------------------------------------------------------------------------------------------


def _load(entry_point: str) -> Callable[..., gym.Env]:
    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


def make_env(env_entry_point: str, wrench_source: Any = None, wrench_horizons_s: Sequence[float] = (0.1,),
             wrench_flatten: bool = False, wrench_source_kwargs: Mapping | None = None, **kwargs: Any) -> gym.Env:
    """Entry point of every registered fdn_env id: the env, wrapped in :class:`WrenchObservation` when asked.

    ``gym.make(id, wrench_source="fdn", wrench_horizons_s=(0.1,), wrench_flatten=False,
    wrench_source_kwargs={...}, **env_kwargs)``; ``wrench_source=None`` (default) gives the bare env.
    """
    env = _load(env_entry_point)(**kwargs)
    if wrench_source is None:
        return env
    wrapped = WrenchObservation(env, wrench_source, horizons_s=wrench_horizons_s, flatten=wrench_flatten,
                                source_kwargs=wrench_source_kwargs)
    wrapped._hide_spec = True
    return wrapped
