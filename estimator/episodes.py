"""The episode record: one recorded or simulated excavation episode, its file format and validation.

The simulator writes episodes, the estimator reads them; the record lives here so that ``estimator`` never
imports ``fdn_env``. One file per episode, in the safetensors format (no pickle, memory-mappable header):

* arrays ``t`` (N,), ``q`` (N, n), ``u`` (N, n), ``wrench_raw`` (N, 6), ``sensor_rotation`` (N, 3, 3),
  ``sensor_position`` (N, 3) and optional per-sample ``extras/<name>`` arrays with first dimension N;
* the metadata as JSON in the safetensors header under the key ``fdn_episode``.

Units are SI (s, rad, Pa, N, Nm, m). ``wrench_raw`` is the F/T reading in the *sensor* frame, channel order
``fx, fy, fz, mx, my, mz``; ``sensor_rotation[k]`` maps sensor-frame vectors to the robot base frame at sample
k (``f_base = R @ f_sensor``). A directory of episodes has a ``manifest.json`` listing the files and their summary;
:func:`load_dataset` opens it lazily, so memory grows only with the episodes actually read.

Every write is atomic (temporary file in the same directory, fsync, rename). Every read is validated and
raises :class:`EpisodeFormatError` naming the file and the field.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from estimator._version import __version__

__all__ = [
    "DEFAULT_U_KIND",
    "EPISODE_SUFFIX",
    "atomic_write_text",
    "canonical_safetensors",
    "MANIFEST_NAME",
    "REQUIRED_METADATA",
    "Episode",
    "EpisodeDataset",
    "EpisodeFormatError",
    "load_dataset",
    "load_episode",
    "read_episode_metadata",
    "save_dataset",
    "save_episode",
    "write_manifest",
    "umask_file_mode",
    "manifest_entry",
]

#: what an episode's ``u`` is when its metadata's ``u_kind`` says nothing: the paper's differential pressures (the
#: authors' recordings, every simulated dataset before the load-pressure option)
DEFAULT_U_KIND = "differential_pressure_pa"

EPISODE_SUFFIX = ".episode.safetensors"
MANIFEST_NAME = "manifest.json"
FORMAT_VERSION = 1
_HEADER_KEY = "fdn_episode"
_EXTRA_PREFIX = "extras/"

#: metadata keys every episode must carry, with the accepted Python types
REQUIRED_METADATA: dict[str, tuple[type, ...]] = {
    "robot": (str,),
    "session": (str,),
    "seed": (int,),
    "version": (str,),
    "sampling_rate_hz": (int, float),
    "material": (dict,),
    "static_window_s": (list, tuple),
}

_CORE_FIELDS = ("t", "q", "u", "wrench_raw", "sensor_rotation", "sensor_position")


class EpisodeFormatError(ValueError):
    """An episode file or object is invalid; the message names the file and the field."""

    def __init__(self, source: str | os.PathLike[str] | None, field_name: str, problem: str):
        self.source = str(source) if source is not None else "<episode>"
        self.field = field_name
        self.problem = problem
        super().__init__(f"{self.source}: field {field_name!r}: {problem}")


@dataclass
class Episode:
    """One excavation episode sampled at a fixed rate.

    Attributes:
        t: (N,) time stamps in s, strictly increasing.
        q: (N, n) joint positions in rad (encoder readings), joints J1..Jn.
        u: (N, n) actuation signal (joint differential pressure in Pa for the hydraulic arm).
        wrench_raw: (N, 6) raw F/T reading in the sensor frame, ``fx, fy, fz`` in N and ``mx, my, mz`` in Nm.
        sensor_rotation: (N, 3, 3) rotation matrices base <- sensor.
        sensor_position: (N, 3) sensor origin in the base frame, m.
        metadata: JSON-serialisable dict; see :data:`REQUIRED_METADATA`.
        extras: optional per-sample arrays (first dimension N), e.g. ground truth ``wrench_true_base`` (N, 6),
            ``contact`` (N,), ``removed_volume`` (N,), ``depth`` (N,), ``tool_position`` (N, 3).
    """

    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    wrench_raw: np.ndarray
    sensor_rotation: np.ndarray
    sensor_position: np.ndarray
    metadata: dict[str, Any]
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return int(self.q.shape[1])

    @property
    def duration_s(self) -> float:
        """Time between the first and last sample, s."""
        return float(self.t[-1] - self.t[0]) if self.n_samples else 0.0

    @property
    def sampling_rate_hz(self) -> float:
        """Nominal sampling rate from the metadata, Hz."""
        return float(self.metadata["sampling_rate_hz"])

    @property
    def name(self) -> str:
        """Episode name (``metadata["name"]`` if present, else session and seed)."""
        return str(
            self.metadata.get("name", f"{self.metadata.get('session', 'episode')}_{self.metadata.get('seed', 0)}")
        )

    def validate(self, source: str | os.PathLike[str] | None = None) -> Episode:
        """Check dtypes, shapes, finiteness, monotonic time and required metadata; return ``self``.

        Raises:
            EpisodeFormatError: naming ``source`` (a file path, if any) and the offending field.
        """
        for name in _CORE_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, np.ndarray):
                raise EpisodeFormatError(source, name, f"expected a numpy array, got {type(value).__name__}")
            if not np.issubdtype(value.dtype, np.floating):
                raise EpisodeFormatError(source, name, f"expected a floating dtype, got {value.dtype}")
        if self.t.dtype != np.float64:
            raise EpisodeFormatError(source, "t", f"time stamps must be float64, got {self.t.dtype}")
        if self.t.ndim != 1 or self.t.shape[0] < 2:
            raise EpisodeFormatError(source, "t", f"expected shape (N,) with N >= 2, got {self.t.shape}")
        n_samples = self.t.shape[0]
        if self.q.ndim != 2 or self.q.shape[0] != n_samples or self.q.shape[1] < 1:
            raise EpisodeFormatError(source, "q", f"expected shape ({n_samples}, n), got {self.q.shape}")
        n_joints = self.q.shape[1]
        expected = {
            "u": (n_samples, n_joints),
            "wrench_raw": (n_samples, 6),
            "sensor_rotation": (n_samples, 3, 3),
            "sensor_position": (n_samples, 3),
        }
        for name, shape in expected.items():
            value = getattr(self, name)
            if value.shape != shape:
                raise EpisodeFormatError(source, name, f"expected shape {shape}, got {value.shape}")
        for name in _CORE_FIELDS:
            _check_finite(source, name, getattr(self, name))
        steps = np.diff(self.t)
        if not np.all(steps > 0):
            k = int(np.argmax(steps <= 0))
            raise EpisodeFormatError(
                source,
                "t",
                f"time stamps must be strictly increasing; t[{k + 1}]={self.t[k + 1]!r} <= t[{k}]={self.t[k]!r}",
            )
        if not isinstance(self.metadata, Mapping):
            raise EpisodeFormatError(source, "metadata", f"expected a dict, got {type(self.metadata).__name__}")
        for key, types in REQUIRED_METADATA.items():
            if key not in self.metadata:
                raise EpisodeFormatError(source, f"metadata.{key}", "required metadata key is missing")
            value = self.metadata[key]
            if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
                names = " or ".join(t.__name__ for t in types)
                raise EpisodeFormatError(source, f"metadata.{key}", f"expected {names}, got {type(value).__name__}")
        rate = float(self.metadata["sampling_rate_hz"])
        if not np.isfinite(rate) or rate <= 0:
            raise EpisodeFormatError(source, "metadata.sampling_rate_hz", f"must be a positive number, got {rate!r}")
        window = self.metadata["static_window_s"]
        if len(window) != 2 or not all(isinstance(w, (int, float)) for w in window) or not window[0] < window[1]:
            raise EpisodeFormatError(
                source, "metadata.static_window_s", f"expected [t1, t2] with t1 < t2, got {window!r}"
            )
        try:
            json.dumps(self.metadata)
        except (TypeError, ValueError) as exc:
            raise EpisodeFormatError(source, "metadata", f"not JSON-serialisable: {exc}") from None
        for name, value in self.extras.items():
            label = f"{_EXTRA_PREFIX}{name}"
            if not isinstance(value, np.ndarray):
                raise EpisodeFormatError(source, label, f"expected a numpy array, got {type(value).__name__}")
            if value.ndim < 1 or value.shape[0] != n_samples:
                raise EpisodeFormatError(
                    source, label, f"expected first dimension {n_samples}, got shape {value.shape}"
                )
            if value.dtype.kind not in "fiub":
                raise EpisodeFormatError(source, label, f"expected a numeric or bool dtype, got {value.dtype}")
            if value.dtype.kind == "f":
                _check_finite(source, label, value)
        return self

    def arrays(self) -> dict[str, np.ndarray]:
        """All arrays as a flat ``{name: array}`` dict in the on-disk naming."""
        out = {name: getattr(self, name) for name in _CORE_FIELDS}
        out.update({f"{_EXTRA_PREFIX}{k}": v for k, v in self.extras.items()})
        return out


def _check_finite(source: Any, name: str, value: np.ndarray) -> None:
    if not np.all(np.isfinite(value)):
        bad = np.argwhere(~np.isfinite(value))[0]
        index = ", ".join(str(int(i)) for i in bad)
        raise EpisodeFormatError(source, name, f"non-finite value {value[tuple(bad)]!r} at index [{index}]")


def umask_file_mode() -> int:
    """Permission bits a plain ``open(path, "w")`` would give a new file: ``0o666 & ~umask``.

    ``tempfile.mkstemp`` creates files 0600 whatever the umask; atomic writers chmod their temporary file to this
    mode so the renamed result respects the umask like any other file.
    """
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _atomic_write_bytes(path: Path, payload: bytes) -> None:
    """Write ``payload`` to ``path`` via a temporary file in the same directory and an atomic rename.

    The file ends up with the umask's permissions (:func:`umask_file_mode`), not mkstemp's 0600.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, umask_file_mode())
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically (temporary file + fsync + rename; umask permissions)."""
    _atomic_write_bytes(Path(path), text.encode("utf-8"))


def save_episode(episode: Episode, path: str | os.PathLike[str]) -> Path:
    """Validate ``episode`` and write it atomically to ``path`` (suffix ``.episode.safetensors`` is added if missing).

    Returns the path written. Nothing is written if validation fails, and an interrupted write leaves no
    partial file behind.
    """
    from safetensors.numpy import save as safetensors_save

    path = Path(path)
    if not path.name.endswith(EPISODE_SUFFIX):
        path = path.with_name(path.name + EPISODE_SUFFIX)
    episode.validate(source=path)
    header = {
        _HEADER_KEY: json.dumps(episode.metadata, sort_keys=True),
        "format_version": str(FORMAT_VERSION),
        "writer_version": __version__,
    }
    arrays = {name: np.ascontiguousarray(value) for name, value in episode.arrays().items()}
    _atomic_write_bytes(path, canonical_safetensors(safetensors_save(arrays, metadata=header)))
    return path


def canonical_safetensors(blob: bytes) -> bytes:
    """``blob`` (a safetensors file) with its JSON header re-written with sorted keys, same length and offsets.

    safetensors writes the ``__metadata__`` entries in a per-process random order, so the same episode saved twice
    would differ in its bytes; sorting makes a file a function of its content (bitwise-reproducible datasets,
    whatever the backend or process that wrote them). The header keeps its length (padded with spaces, as
    safetensors itself pads), so the tensor offsets are untouched.
    """
    n = int.from_bytes(blob[:8], "little")
    header = json.loads(blob[8:8 + n].decode("utf-8"))
    if isinstance(header.get("__metadata__"), dict):
        header["__metadata__"] = dict(sorted(header["__metadata__"].items()))
    text = json.dumps(header, sort_keys=True, separators=(",", ":")).encode("utf-8")
    if len(text) > n:  # cannot happen for safetensors' own compact JSON; keep the file as written
        return blob
    return blob[:8] + text + b" " * (n - len(text)) + blob[8 + n:]


def read_episode_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read only the metadata of an episode file (cheap: the safetensors header), validated as JSON."""
    handle = _open(path)
    with handle as fh:
        return _parse_metadata(path, fh.metadata())


def _open(path: str | os.PathLike[str]):
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise EpisodeFormatError(path, "<file>", "file does not exist")
    try:
        return safe_open(str(path), framework="np")
    except Exception as exc:  # safetensors raises its own error types for truncated/corrupt headers
        raise EpisodeFormatError(path, "<header>", f"not a readable episode file ({exc})") from None


def _parse_metadata(path: Any, header: Mapping[str, str] | None) -> dict[str, Any]:
    if not header or _HEADER_KEY not in header:
        raise EpisodeFormatError(path, "metadata", f"header has no {_HEADER_KEY!r} entry (not an fdn episode file)")
    try:
        version = int(header.get("format_version", "0"))
    except ValueError:
        raise EpisodeFormatError(path, "format_version", f"not an integer: {header.get('format_version')!r}") from None
    if version > FORMAT_VERSION:
        raise EpisodeFormatError(
            path, "format_version", f"file format {version} is newer than supported ({FORMAT_VERSION})"
        )
    try:
        metadata = json.loads(header[_HEADER_KEY])
    except json.JSONDecodeError as exc:
        raise EpisodeFormatError(path, "metadata", f"invalid JSON ({exc})") from None
    if not isinstance(metadata, dict):
        raise EpisodeFormatError(path, "metadata", f"expected a JSON object, got {type(metadata).__name__}")
    return metadata


def load_episode(path: str | os.PathLike[str]) -> Episode:
    """Load and validate one episode file.

    Raises:
        EpisodeFormatError: the file is missing, truncated or corrupted, a required field is missing, or a value
            has the wrong dtype or shape, is not finite, or the time stamps are not strictly increasing. The
            message names the file and the field.
    """
    path = Path(path)
    with _open(path) as fh:
        metadata = _parse_metadata(path, fh.metadata())
        keys = set(fh.keys())
        arrays: dict[str, np.ndarray] = {}
        for name in _CORE_FIELDS:
            if name not in keys:
                raise EpisodeFormatError(path, name, "required field is missing")
        for name in sorted(keys):
            try:
                arrays[name] = fh.get_tensor(name)
            except Exception as exc:
                raise EpisodeFormatError(path, name, f"cannot read array data ({exc})") from None
    extras = {k[len(_EXTRA_PREFIX) :]: v for k, v in arrays.items() if k.startswith(_EXTRA_PREFIX)}
    unknown = sorted(k for k in arrays if k not in _CORE_FIELDS and not k.startswith(_EXTRA_PREFIX))
    if unknown:
        raise EpisodeFormatError(path, unknown[0], "unknown field in episode file")
    episode = Episode(metadata=metadata, extras=extras, **{name: arrays[name] for name in _CORE_FIELDS})
    return episode.validate(source=path)


# ----------------------------------------------------------------------------------------------------------
# datasets: a directory of episode files with a manifest


def manifest_entry(episode: Episode, filename: str) -> dict[str, Any]:
    """The manifest row describing ``episode`` stored as ``filename`` (relative to the dataset directory)."""
    return {
        "file": filename,
        "name": episode.name,
        "session": episode.metadata["session"],
        "seed": episode.metadata["seed"],
        "n_samples": episode.n_samples,
        "n_joints": episode.n_joints,
        "duration_s": round(episode.duration_s, 6),
    }


def write_manifest(
    directory: str | os.PathLike[str], entries: list[dict[str, Any]], info: dict[str, Any] | None = None
) -> Path:
    """Atomically write ``manifest.json`` listing ``entries`` (see :func:`manifest_entry`) in ``directory``."""
    directory = Path(directory)
    document = {
        "format_version": FORMAT_VERSION,
        "writer_version": __version__,
        "info": info or {},
        "episodes": entries,
    }
    path = directory / MANIFEST_NAME
    _atomic_write_bytes(path, (json.dumps(document, indent=2, sort_keys=False) + "\n").encode("utf-8"))
    return path


def save_dataset(
    episodes: Iterable[Episode], directory: str | os.PathLike[str], info: dict[str, Any] | None = None
) -> EpisodeDataset:
    """Write ``episodes`` as ``<name>.episode.safetensors`` files plus a manifest; return the opened dataset."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    entries = []
    for episode in episodes:
        filename = f"{episode.name}{EPISODE_SUFFIX}"
        if any(e["file"] == filename for e in entries):
            raise EpisodeFormatError(directory / filename, "metadata.name", "two episodes share this name")
        save_episode(episode, directory / filename)
        entries.append(manifest_entry(episode, filename))
    write_manifest(directory, entries, info)
    return load_dataset(directory)


class EpisodeDataset:
    """A lazily loaded directory of episodes.

    ``len(ds)``, ``ds[i]`` (loads and validates one episode; a small LRU cache keeps the last few),
    iteration, ``ds.manifest`` (one summary dict per episode: file, name, session, seed, n_samples,
    duration_s) and ``ds.select(sessions=...)``. Memory is proportional to the episodes actually read.
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        entries: list[dict[str, Any]],
        info: dict[str, Any],
        cache_size: int = 4,
    ):
        self.directory = Path(directory)
        self.manifest = entries
        self.info = info
        self._cache: OrderedDict[int, Episode] = OrderedDict()
        self._cache_size = cache_size

    def __len__(self) -> int:
        return len(self.manifest)

    def __getitem__(self, index: int) -> Episode:
        if not -len(self) <= index < len(self):
            raise IndexError(f"{self.directory}: episode index {index} out of range for {len(self)} episodes")
        index %= len(self)
        if index in self._cache:
            self._cache.move_to_end(index)
            return self._cache[index]
        entry = self.manifest[index]
        episode = self._load_entry(entry)
        if episode.n_samples != entry["n_samples"]:
            raise EpisodeFormatError(
                self.directory / entry["file"],
                "n_samples",
                f"manifest says {entry['n_samples']}, file has {episode.n_samples}",
            )
        self._cache[index] = episode
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return episode

    def _load_entry(self, entry: dict[str, Any]) -> Episode:
        """Read the episode a manifest row describes (subclasses for other on-disk layouts override this)."""
        return load_episode(self.directory / entry["file"])

    def __iter__(self) -> Iterator[Episode]:
        for i in range(len(self)):
            yield self[i]

    @property
    def names(self) -> list[str]:
        """Episode names in manifest order."""
        return [e["name"] for e in self.manifest]

    def index_of(self, name: str) -> int:
        """Index of the episode called ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{self.directory}: no episode named {name!r}; have {self.names}") from None

    def path(self, index: int) -> Path:
        """File path of episode ``index``."""
        return self.directory / self.manifest[index]["file"]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.directory)!r}, {len(self)} episodes)"


def load_dataset(directory: str | os.PathLike[str], cache_size: int = 4) -> EpisodeDataset:
    """Open a directory of episodes lazily.

    Uses ``manifest.json`` when present (validating that every listed file exists); otherwise scans for
    ``*.episode.safetensors`` files and reads only their headers.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory}: dataset directory does not exist")
    manifest_path = directory / MANIFEST_NAME
    if manifest_path.is_file():
        try:
            document = json.loads(manifest_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise EpisodeFormatError(manifest_path, "<json>", f"invalid JSON ({exc})") from None
        if not isinstance(document, dict) or not isinstance(document.get("episodes"), list):
            raise EpisodeFormatError(manifest_path, "episodes", "expected an object with an 'episodes' list")
        entries = document["episodes"]
        for i, entry in enumerate(entries):
            for key in ("file", "name", "session", "n_samples"):
                if not isinstance(entry, dict) or key not in entry:
                    raise EpisodeFormatError(manifest_path, f"episodes[{i}].{key}", "required manifest key is missing")
            if not (directory / entry["file"]).is_file():
                raise EpisodeFormatError(
                    manifest_path, f"episodes[{i}].file", f"listed file {entry['file']!r} does not exist"
                )
        return EpisodeDataset(directory, entries, document.get("info", {}), cache_size)
    files = sorted(directory.glob(f"*{EPISODE_SUFFIX}"))
    if not files:
        raise FileNotFoundError(f"{directory}: no {MANIFEST_NAME} and no *{EPISODE_SUFFIX} files")
    entries = []
    for path in files:
        with _open(path) as fh:
            metadata = _parse_metadata(path, fh.metadata())
            n_samples = int(fh.get_slice("t").get_shape()[0]) if "t" in fh.keys() else 0
        entries.append(
            {
                "file": path.name,
                "name": str(metadata.get("name", path.name[: -len(EPISODE_SUFFIX)])),
                "session": metadata.get("session", "unknown"),
                "seed": metadata.get("seed"),
                "n_samples": n_samples,
            }
        )
    return EpisodeDataset(directory, entries, {}, cache_size)
