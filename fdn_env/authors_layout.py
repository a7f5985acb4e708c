"""Reader (and a test writer) for the FDN authors' preprocessed per-episode ``.npy`` layout.

The authors publish their hydraulic dataset after preprocessing (``fdn_reference_code.md`` §4.1-4.4) as one
folder per modality under a root directory, each holding ``<episode>.npy`` float32 arrays of shape (N, 6), rows
at 100 Hz, channels J1..J6 or ``fx, fy, fz, mx, my, mz``:

===================  =========  ==================================================================  ========
folder               field      content                                                             required
===================  =========  ==================================================================  ========
``npy_jointpos6``    ``dq``     joint positions relative to the first sample (causally filtered)    yes
``npy_jointpos6_0``  ``q0``     the first sample's joint positions, repeated on every row (rad)     yes
``npy_ft``           ``ft``     denoised F/T wrench (15 Hz zero-phase low-pass), robot base frame   yes
``npy_jointvel6``    ``qvel``   joint velocities (causal Savitzky-Golay), rad/s                     no
``npy_jointacc6``    ``qacc``   joint accelerations, rad/s²                                         no
``npy_jtorque6``     ``dp``     joint differential pressure Δp (offset removed), Pa                 no
===================  =========  ==================================================================  ========

:func:`load_authors_episode` turns one episode into an :class:`estimator.episodes.Episode`:
``q = dq + q0``, ``u = Δp`` (zeros when ``npy_jtorque6`` is absent, ``metadata["u_available"] = False``),
``wrench_raw = ft`` with ``sensor_rotation = I`` and ``sensor_position = 0`` (the file is already in the base
frame), ``t = k / sampling_rate_hz``, and ``extras["qvel"]``/``extras["qacc"]`` when those folders exist. The
session is inferred from the name (``*1st_Test*`` → ``soft``, ``*2nd_Test*`` → ``stiff``, else ``unknown``)
and ``static_window_s`` follows the authors' rule (§4.2), clipped to the episode.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from estimator._version import __version__
from estimator.episodes import Episode, EpisodeDataset, EpisodeFormatError

__all__ = [
    "AUTHORS_FOLDERS",
    "REQUIRED_FIELDS",
    "AuthorsDataset",
    "is_authors_layout",
    "list_authors_episodes",
    "load_authors_episode",
    "write_authors_episode",
]

#: field -> folder name under the layout root
AUTHORS_FOLDERS: dict[str, str] = {
    "dq": "npy_jointpos6",
    "qvel": "npy_jointvel6",
    "qacc": "npy_jointacc6",
    "dp": "npy_jtorque6",
    "q0": "npy_jointpos6_0",
    "ft": "npy_ft",
}
REQUIRED_FIELDS = ("dq", "q0", "ft")
ROBOT_NAME = "hydra-uw3"


def is_authors_layout(root: str | os.PathLike[str]) -> bool:
    """True when ``root`` holds the required ``npy_jointpos6``, ``npy_jointpos6_0`` and ``npy_ft`` folders."""
    root = Path(root)
    return root.is_dir() and all((root / AUTHORS_FOLDERS[f]).is_dir() for f in REQUIRED_FIELDS)


def list_authors_episodes(root: str | os.PathLike[str]) -> list[str]:
    """Sorted episode names (file stems) present in every required folder of the layout at ``root``."""
    root = Path(root)
    if not is_authors_layout(root):
        missing = [AUTHORS_FOLDERS[f] for f in REQUIRED_FIELDS if not (root / AUTHORS_FOLDERS[f]).is_dir()]
        raise FileNotFoundError(f"{root}: not an FDN authors' npy layout; missing folders {missing}")
    stems = [{p.stem for p in (root / AUTHORS_FOLDERS[f]).glob("*.npy")} for f in REQUIRED_FIELDS]
    names = sorted(set.intersection(*stems))
    if not names:
        raise FileNotFoundError(f"{root}: no episode has all of {[AUTHORS_FOLDERS[f] for f in REQUIRED_FIELDS]}")
    return names


def _session_from_name(name: str) -> str:
    if "1st_Test" in name:
        return "soft"
    if "2nd_Test" in name:
        return "stiff"
    return "unknown"


def _static_window(name: str, duration_s: float) -> list[float]:
    """The authors' non-contact window (§4.2), clipped to ``[0, duration_s]``; the first second if it falls outside."""
    if "1st_Test" in name or "2nd_Test_6" in name:
        window = [10.0, 20.0]
    elif "2nd_Test_5" in name:
        window = [70.0, 80.0]
    else:
        window = [50.0, 60.0]
    if window[1] > duration_s:
        window = [0.0, max(min(1.0, duration_s), 1e-3)]
    return window


def _read_array(path: Path, field: str, n_rows: int | None) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise EpisodeFormatError(path, field, f"cannot read .npy file ({exc})") from None
    if arr.ndim == 1 and field == "q0" and arr.shape[0] == 6:
        arr = np.broadcast_to(arr, (n_rows or 1, 6))
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise EpisodeFormatError(path, field, f"expected shape (N, 6), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise EpisodeFormatError(path, field, f"expected a numeric dtype, got {arr.dtype}")
    if n_rows is not None and arr.shape[0] != n_rows:
        raise EpisodeFormatError(path, field, f"expected {n_rows} rows like npy_jointpos6, got {arr.shape[0]}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        row = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise EpisodeFormatError(path, field, f"non-finite value in row {row}")
    return arr


def load_authors_episode(root: str | os.PathLike[str], name: str, sampling_rate_hz: float = 100.0) -> Episode:
    """Load episode ``name`` (file stem) of the layout at ``root`` as a validated :class:`Episode`.

    Raises:
        FileNotFoundError: a required folder or file is missing (the message names it).
        EpisodeFormatError: an array has the wrong shape or row count or holds non-finite values.
    """
    root = Path(root)
    paths = {field: root / folder / f"{name}.npy" for field, folder in AUTHORS_FOLDERS.items()}
    for field in REQUIRED_FIELDS:
        if not paths[field].is_file():
            raise FileNotFoundError(f"{paths[field]}: required file for field {field!r} is missing")
    dq = _read_array(paths["dq"], "dq", None)
    n = dq.shape[0]
    if n < 2:
        raise EpisodeFormatError(paths["dq"], "dq", f"need at least 2 rows, got {n}")
    arrays = {"dq": dq}
    for field in ("q0", "ft", "qvel", "qacc", "dp"):
        if paths[field].is_file():
            arrays[field] = _read_array(paths[field], field, n)
    u_available = "dp" in arrays
    t = np.arange(n, dtype=np.float64) / float(sampling_rate_hz)
    extras = {key: arrays[key] for key in ("qvel", "qacc") if key in arrays}
    metadata: dict[str, Any] = {
        "name": name,
        "robot": ROBOT_NAME,
        "session": _session_from_name(name),
        "seed": 0,
        "version": __version__,
        "sampling_rate_hz": float(sampling_rate_hz),
        "material": {},
        "static_window_s": _static_window(name, float(t[-1])),
        "source": "fdn-authors-npy",
        "source_root": str(root),
        "wrench_frame": "base",
        "wrench_denoised": True,
        "u_available": u_available,
    }
    episode = Episode(
        t=t,
        q=arrays["dq"] + arrays["q0"],
        u=arrays["dp"] if u_available else np.zeros((n, 6)),
        wrench_raw=arrays["ft"],
        sensor_rotation=np.broadcast_to(np.eye(3), (n, 3, 3)).copy(),
        sensor_position=np.zeros((n, 3)),
        metadata=metadata,
        extras=extras,
    )
    return episode.validate(source=paths["dq"])


def write_authors_episode(root: str | os.PathLike[str], name: str, arrays: Mapping[str, np.ndarray]) -> list[Path]:
    """Write one episode in the authors' layout (used by tests and converters); returns the files written.

    ``arrays`` maps fields of :data:`AUTHORS_FOLDERS` (``dq``, ``q0``, ``ft`` required) to (N, 6) arrays; each is
    saved as float32 ``<root>/<folder>/<name>.npy``.
    """
    root = Path(root)
    missing = [f for f in REQUIRED_FIELDS if f not in arrays]
    unknown = sorted(set(arrays) - set(AUTHORS_FOLDERS))
    if missing or unknown:
        raise ValueError(f"write_authors_episode({name!r}): missing fields {missing}, unknown fields {unknown}")
    written = []
    for field, value in arrays.items():
        value = np.asarray(value, dtype=np.float32)
        if value.ndim != 2 or value.shape[1] != 6:
            raise ValueError(f"write_authors_episode({name!r}): field {field!r} must be (N, 6), got {value.shape}")
        path = root / AUTHORS_FOLDERS[field] / f"{name}.npy"
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, value)
        written.append(path)
    return written


class AuthorsDataset(EpisodeDataset):
    """The episodes of an authors' layout root, loaded lazily; the same interface as ``EpisodeDataset``.

    ``len(ds)``, ``ds[i]`` -> :class:`Episode`, iteration, ``ds.names``, ``ds.index_of(name)`` and
    ``ds.manifest`` (one dict per episode with ``name``, ``session``, ``n_samples``, ``file``).
    """

    def __init__(self, root: str | os.PathLike[str], sampling_rate_hz: float = 100.0, cache_size: int = 4):
        directory = Path(root)
        self.sampling_rate_hz = float(sampling_rate_hz)
        entries: list[dict[str, Any]] = []
        for name in list_authors_episodes(directory):
            path = directory / AUTHORS_FOLDERS["dq"] / f"{name}.npy"
            shape = np.load(path, mmap_mode="r", allow_pickle=False).shape
            entries.append(
                {
                    "file": str(path.relative_to(directory)),
                    "name": name,
                    "session": _session_from_name(name),
                    "n_samples": int(shape[0]) if len(shape) else 0,
                    "duration_s": round(max(int(shape[0]) - 1, 0) / self.sampling_rate_hz, 6) if len(shape) else 0.0,
                }
            )
        super().__init__(directory, entries, {"layout": "fdn-authors-npy"}, cache_size=cache_size)

    def _load_entry(self, entry: dict[str, Any]) -> Episode:
        return load_authors_episode(self.directory, entry["name"], self.sampling_rate_hz)
