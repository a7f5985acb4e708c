"""Dataset generation: simulate many episodes in parallel processes and write them as an episode dataset.

The default layout is the paper's (Table I): 6 ``soft`` + 6 ``stiff`` episodes named ``soft-1`` .. ``stiff-6``
whose durations follow the scripted operator's plan (150-600 s). Episode ``i`` gets the seed
``SeedSequence([seed, i])`` (first 32-bit word), so a dataset is reproducible from one base seed and episodes
are independent of the number of workers and of the completion order.

Two backends run the episodes:

* ``"process"`` (default): a local process pool; each worker process simulates one episode and writes its file
  directly (atomic).
* ``"ray"``: one Ray task per episode (``pip install "fdn-env[ray]"``), so the episodes can run on a Ray cluster's
  machines; a task returns its episode and the parent writes the file (no shared file system needed). The files are
  bitwise-identical to the process backend's for the same specs. An already initialised Ray (``ray.init(...)``,
  or ``RAY_ADDRESS`` naming a cluster) is used as it is; otherwise a local instance is started for the run
  (``workers`` CPUs) and shut down afterwards. Every node needs this package installed.

Either way the parent writes ``manifest.json`` (in spec order) only after every episode has succeeded, so a failed
run never looks complete. Stiff episodes (about 3x longer plans) are submitted first to balance the workers.
"""

from __future__ import annotations

import multiprocessing
import os
import platform
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from estimator.episodes import EPISODE_SUFFIX, Episode, manifest_entry, save_episode, write_manifest

__all__ = ["BACKENDS", "EpisodeSpec", "GenerationResult", "default_specs", "episode_seed", "generate_dataset"]

SESSIONS = ("soft", "stiff")
#: execution backends of :func:`generate_dataset`
BACKENDS = ("process", "ray")
EpisodeFn = Callable[..., Episode]


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to simulate: file/episode ``name``, ``session``, ``seed`` and ``seconds`` (None: plan length)."""

    name: str
    session: str
    seed: int
    seconds: float | None = None


@dataclass
class GenerationResult:
    """What :func:`generate_dataset` produced: the directory, manifest entries, wall time in s."""

    directory: Path
    entries: list[dict[str, Any]]
    wall_s: float
    workers: int
    summary: dict[str, Any] | None = None
    summary_paths: dict[str, Path] = field(default_factory=dict)

    @property
    def robot_time_s(self) -> float:
        """Total simulated duration of all episodes, s."""
        return float(sum(e["duration_s"] for e in self.entries))


def episode_seed(base_seed: int, index: int) -> int:
    """Seed of episode ``index`` in a dataset generated with ``base_seed`` (a 31-bit non-negative int)."""
    word = np.random.SeedSequence([int(base_seed), int(index)]).generate_state(1)[0]
    return int(word) & 0x7FFFFFFF


def default_specs(
    episodes: int | None = None, session: str | None = None, seconds: float | None = None, seed: int = 0
) -> list[EpisodeSpec]:
    """The episodes of ``fdn simulate``.

    Args:
        episodes: number of episodes; None gives 12 (both sessions) or 6 (one session).
        session: ``"soft"`` or ``"stiff"`` for a one-session dataset; None splits the episodes into a soft first
            half (the larger one when odd) and a stiff second half, as in the paper.
        seconds: fixed duration of every episode, s; None follows the operator's plan.
        seed: base seed (see :func:`episode_seed`).
    """
    if session is not None and session not in SESSIONS:
        raise ValueError(f"session must be one of {SESSIONS} or None, got {session!r}")
    if episodes is None:
        episodes = 6 if session else 12
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if seconds is not None and not seconds > 0:
        raise ValueError(f"seconds must be > 0, got {seconds!r}")
    if session is None:
        n_soft = (episodes + 1) // 2
        sessions = ["soft"] * n_soft + ["stiff"] * (episodes - n_soft)
    else:
        sessions = [session] * episodes
    specs, counters = [], dict.fromkeys(SESSIONS, 0)
    for i, sess in enumerate(sessions):
        counters[sess] += 1
        specs.append(EpisodeSpec(f"{sess}-{counters[sess]}", sess, episode_seed(seed, i), seconds))
    return specs


def _default_episode_fn() -> EpisodeFn:
    from fdn_env.dataset import simulate_episode

    return simulate_episode


def _simulate(episode_fn: EpisodeFn | None, spec: EpisodeSpec) -> Episode:
    """Simulate ``spec`` (named after it)."""
    fn = episode_fn if episode_fn is not None else _default_episode_fn()
    episode = fn(seed=spec.seed, session=spec.session, seconds=spec.seconds)
    episode.metadata = {**episode.metadata, "name": spec.name}
    return episode


def _save(episode: Episode, spec: EpisodeSpec, directory: str | Path, start: float) -> dict[str, Any]:
    """Write ``episode`` as ``<name>.episode.safetensors`` into ``directory``; its manifest entry (``wall_s`` since
    ``start``, a ``time.perf_counter()`` value)."""
    path = save_episode(episode, Path(directory) / f"{spec.name}{EPISODE_SUFFIX}")
    entry = manifest_entry(episode, path.name)
    entry["wall_s"] = round(time.perf_counter() - start, 3)
    return entry


def _simulate_and_save(episode_fn: EpisodeFn | None, spec: EpisodeSpec, directory: str) -> dict[str, Any]:
    """Worker: simulate ``spec``, write ``<name>.episode.safetensors`` into ``directory``; return its manifest entry."""
    start = time.perf_counter()
    return _save(_simulate(episode_fn, spec), spec, directory, start)


def _simulate_timed(episode_fn: EpisodeFn | None, spec: EpisodeSpec) -> tuple[Episode, float]:
    """Ray task body: the episode of ``spec`` and the seconds it took to simulate."""
    start = time.perf_counter()
    episode = _simulate(episode_fn, spec)
    return episode, time.perf_counter() - start


#: modules whose source determines the simulated data (their hash identifies the simulator build)
SIMULATOR_MODULES = (
    "arm_model", "dataset", "grinding", "hydraulics", "kernels", "operator", "sensors", "sessions", "sim",
)


def simulator_fingerprint() -> str:
    """SHA-256 (first 16 hex digits) of the simulator's source files: changes whenever the physics code does."""
    import hashlib

    digest = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in SIMULATOR_MODULES:
        digest.update((here / f"{name}.py").read_bytes())
    return digest.hexdigest()[:16]


def _versions() -> dict[str, str]:
    from importlib import metadata

    versions = {"python": platform.python_version(), "numpy": np.__version__}
    for dist in ("mujoco", "gymnasium", "fdn-env"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
            pass
    return versions


def generate_dataset(
    directory: str | os.PathLike[str],
    specs: Sequence[EpisodeSpec],
    workers: int | None = None,
    episode_fn: EpisodeFn | None = None,
    progress: bool = True,
    summary: bool = True,
    mp_context: str | None = None,
    info: dict[str, Any] | None = None,
    backend: str = "process",
) -> GenerationResult:
    """Simulate ``specs`` into ``directory`` (files + ``manifest.json``) and optionally write the dataset summary.

    Args:
        directory: output directory (created); existing episode files of the same names are replaced.
        specs: episodes to simulate (see :func:`default_specs`).
        workers: processes; None = min(2, CPUs, episodes). 1 runs in this process. With ``backend="ray"``: the
            most episodes in flight at once (None: no limit, the cluster's CPUs decide) and the CPUs of the local
            Ray instance started when none is initialised (None: all of this machine's).
        episode_fn: ``fn(seed=, session=, seconds=) -> Episode``; default ``fdn_env.dataset.simulate_episode``.
            Must be picklable (a module-level function) when ``workers > 1`` or with Ray.
        progress: show a tqdm progress bar (one tick per finished episode).
        summary: compute the Table-I summary and write ``summary.json/.md`` and ``energy_spectrum.png``.
        mp_context: multiprocessing start method (default ``"forkserver"`` where available, else ``"spawn"``).
        info: extra entries for the manifest's ``info``.
        backend: ``"process"`` (local process pool) or ``"ray"`` (Ray tasks; see the module docstring).

    Raises:
        RuntimeError: an episode failed; the message names it (the manifest is not written).
    """
    from tqdm.auto import tqdm

    if not specs:
        raise ValueError("generate_dataset: no episodes to generate")
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"generate_dataset: episode names must be unique, got {names}")
    if backend not in BACKENDS:
        raise ValueError(f"generate_dataset: backend must be one of {BACKENDS}, got {backend!r}")
    if workers is not None and int(workers) < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if backend == "process":
        cpus = os.cpu_count() or 1
        workers = min(2, cpus, len(specs)) if workers is None else int(workers)
        workers = min(workers, len(specs))
    start = time.perf_counter()
    entries: dict[int, dict[str, Any]] = {}
    bar = tqdm(total=len(specs), unit="episode", desc=f"simulate -> {directory.name}", disable=not progress)
    try:
        if backend == "ray":
            workers = _run_ray(episode_fn, specs, directory, workers, entries, bar)
        elif workers == 1:
            for i, spec in enumerate(specs):
                entries[i] = _run_checked(episode_fn, spec, directory)
                bar.update(1)
        else:
            if mp_context is None:
                mp_context = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
            context = multiprocessing.get_context(mp_context)
            with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                order = _submission_order(specs)
                pending: dict[Future, int] = {
                    pool.submit(_simulate_and_save, episode_fn, specs[i], str(directory)): i for i in order
                }
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for future in done:
                        i = pending.pop(future)
                        try:
                            entries[i] = future.result()
                        except Exception as exc:
                            for other in pending:
                                other.cancel()
                            raise RuntimeError(f"episode {specs[i].name!r} ({asdict(specs[i])}) failed: {exc}") from exc
                        bar.update(1)
    finally:
        bar.close()
    wall_s = time.perf_counter() - start
    ordered = [entries[i] for i in range(len(specs))]
    manifest_info = {
        "generator": "fdn_env.generate",
        "specs": [asdict(s) for s in specs],
        "backend": backend,
        "workers": workers,
        "wall_s": round(wall_s, 3),
        "versions": _versions(),
        "simulator_fingerprint": simulator_fingerprint(),
        **(info or {}),
    }
    write_manifest(directory, ordered, manifest_info)
    result = GenerationResult(directory=directory, entries=ordered, wall_s=wall_s, workers=workers)
    if summary:
        from estimator.episodes import load_dataset
        from fdn_env.dataset_stats import dataset_summary, write_summary

        result.summary = dataset_summary(load_dataset(directory, cache_size=1))
        result.summary_paths = write_summary(result.summary, directory)
    return result


def _submission_order(specs: Sequence[EpisodeSpec]) -> list[int]:
    """Indices of ``specs``, longest first (stiff plans are ~3x longer), so no worker is left with a long one last."""
    return sorted(range(len(specs)), key=lambda i: (specs[i].session != "stiff", i))


def _run_ray(
    episode_fn: EpisodeFn | None,
    specs: Sequence[EpisodeSpec],
    directory: Path,
    workers: int | None,
    entries: dict[int, dict[str, Any]],
    bar: Any,
) -> int:
    """Simulate ``specs`` as Ray tasks (at most ``workers`` in flight), writing each file here as its task returns.

    Fills ``entries`` (spec index -> manifest entry); returns the parallelism used (tasks in flight at most).
    """
    try:
        import ray
    except ImportError:
        raise ImportError('backend="ray" needs Ray: pip install "fdn-env[ray]" (or pip install ray)') from None
    started = not ray.is_initialized()
    if started:
        if os.environ.get("RAY_ADDRESS"):
            ray.init()  # the cluster RAY_ADDRESS names
        else:
            ray.init(num_cpus=workers, include_dashboard=False)
    try:
        cluster_cpus = max(int(ray.cluster_resources().get("CPU", 1)), 1)
        limit = min(int(workers) if workers is not None else cluster_cpus, len(specs))
        task = ray.remote(num_cpus=1)(_simulate_timed)
        fn_ref = ray.put(episode_fn)
        queue = _submission_order(specs)
        pending: dict[Any, int] = {}
        while queue or pending:
            while queue and len(pending) < limit:
                i = queue.pop(0)
                pending[task.remote(fn_ref, specs[i])] = i
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(ref)
            try:
                episode, sim_s = ray.get(ref)
            except Exception as exc:
                for other in pending:
                    ray.cancel(other)
                cause = getattr(exc, "cause", None) or exc
                raise RuntimeError(f"episode {specs[i].name!r} ({asdict(specs[i])}) failed: {cause}") from exc
            entries[i] = _save(episode, specs[i], directory, time.perf_counter() - sim_s)
            bar.update(1)
        return limit
    finally:
        if started:
            ray.shutdown()


def _run_checked(episode_fn: EpisodeFn | None, spec: EpisodeSpec, directory: Path) -> dict[str, Any]:
    try:
        return _simulate_and_save(episode_fn, spec, str(directory))
    except Exception as exc:
        raise RuntimeError(f"episode {spec.name!r} ({asdict(spec)}) failed: {exc}") from exc
