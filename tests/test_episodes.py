"""Episode record: round trip, validation errors that name file and field, atomic writes, lazy datasets."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from estimator import episodes as ep_mod
from estimator.episodes import (
    EpisodeFormatError,
    load_dataset,
    load_episode,
    read_episode_metadata,
    save_dataset,
    save_episode,
)
from estimator.testing import synthetic_episode


def test_round_trip_is_bit_exact(tmp_path: Path) -> None:
    episode = synthetic_episode(n_samples=500, seed=3)
    path = save_episode(episode, tmp_path / "one")
    assert path.name.endswith(".episode.safetensors")
    loaded = load_episode(path)
    for name, value in episode.arrays().items():
        other = loaded.arrays()[name]
        assert other.dtype == value.dtype and other.shape == value.shape
        assert np.array_equal(other.view(np.uint8), np.ascontiguousarray(value).view(np.uint8)), name
    assert loaded.metadata == episode.metadata
    assert read_episode_metadata(path)["seed"] == 3


def test_truncated_file_names_file(tmp_path: Path) -> None:
    path = save_episode(synthetic_episode(n_samples=300), tmp_path / "trunc")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(EpisodeFormatError) as info:
        load_episode(path)
    assert str(path) in str(info.value)


def test_corrupted_header_names_file(tmp_path: Path) -> None:
    path = save_episode(synthetic_episode(n_samples=300), tmp_path / "corrupt")
    data = bytearray(path.read_bytes())
    data[8:20] = b"\xff" * 12
    path.write_bytes(bytes(data))
    with pytest.raises(EpisodeFormatError, match=str(path)):
        load_episode(path)


def _write_raw(path: Path, arrays: dict[str, np.ndarray], metadata: dict) -> Path:
    from safetensors.numpy import save_file

    save_file(arrays, str(path), metadata={"fdn_episode": json.dumps(metadata), "format_version": "1"})
    return path


def test_nan_is_refused_with_field_name(tmp_path: Path) -> None:
    episode = synthetic_episode(n_samples=300)
    arrays = episode.arrays()
    arrays["u"] = arrays["u"].copy()
    arrays["u"][17, 2] = np.nan
    path = _write_raw(tmp_path / "nan.episode.safetensors", arrays, episode.metadata)
    with pytest.raises(EpisodeFormatError) as info:
        load_episode(path)
    assert info.value.field == "u" and "[17, 2]" in str(info.value) and str(path) in str(info.value)


def test_missing_field_is_refused(tmp_path: Path) -> None:
    episode = synthetic_episode(n_samples=300)
    arrays = episode.arrays()
    del arrays["wrench_raw"]
    path = _write_raw(tmp_path / "missing.episode.safetensors", arrays, episode.metadata)
    with pytest.raises(EpisodeFormatError) as info:
        load_episode(path)
    assert info.value.field == "wrench_raw" and str(path) in str(info.value)


def test_missing_metadata_key_is_refused(tmp_path: Path) -> None:
    episode = synthetic_episode(n_samples=300)
    metadata = dict(episode.metadata)
    del metadata["sampling_rate_hz"]
    path = _write_raw(tmp_path / "meta.episode.safetensors", episode.arrays(), metadata)
    with pytest.raises(EpisodeFormatError) as info:
        load_episode(path)
    assert info.value.field == "metadata.sampling_rate_hz"


def test_wrong_shape_is_refused(tmp_path: Path) -> None:
    episode = synthetic_episode(n_samples=300)
    arrays = episode.arrays()
    arrays["wrench_raw"] = arrays["wrench_raw"][:, :5].copy()
    path = _write_raw(tmp_path / "shape.episode.safetensors", arrays, episode.metadata)
    with pytest.raises(EpisodeFormatError) as info:
        load_episode(path)
    assert info.value.field == "wrench_raw" and "(300, 6)" in str(info.value)


def test_non_monotonic_time_is_refused(tmp_path: Path) -> None:
    episode = synthetic_episode(n_samples=300)
    episode.t = episode.t.copy()
    episode.t[100] = episode.t[99]
    with pytest.raises(EpisodeFormatError) as info:
        save_episode(episode, tmp_path / "time")
    assert info.value.field == "t"
    assert not list(tmp_path.iterdir()), "a refused save must not leave a file"


def test_interrupted_write_leaves_no_partial_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    episode = synthetic_episode(n_samples=300)
    target = tmp_path / "keep.episode.safetensors"
    save_episode(episode, target)
    before = target.read_bytes()

    def boom(fd: int) -> None:
        raise KeyboardInterrupt("power cut")

    monkeypatch.setattr(ep_mod.os, "fsync", boom)
    with pytest.raises(KeyboardInterrupt):
        save_episode(synthetic_episode(n_samples=300, seed=9), target)
    assert target.read_bytes() == before, "the old file must survive an interrupted overwrite"
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name], "no temporary file may remain"


def test_dataset_manifest_and_lazy_loading(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    episodes = [synthetic_episode(n_samples=200 + 10 * i, seed=i, session=("soft", "stiff")[i % 2]) for i in range(5)]
    ds = save_dataset(episodes, tmp_path / "ds")
    assert len(ds) == 5 and [e["n_samples"] for e in ds.manifest] == [200, 210, 220, 230, 240]
    calls: list[str] = []
    real = ep_mod.load_episode
    monkeypatch.setattr(ep_mod, "load_episode", lambda p: calls.append(str(p)) or real(p))
    reopened = load_dataset(tmp_path / "ds")
    assert calls == [], "opening a dataset must not read episodes"
    third = reopened[2]
    assert len(calls) == 1 and third.n_samples == 220 and np.array_equal(third.q, episodes[2].q)
    assert reopened.index_of(episodes[4].name) == 4


def test_dataset_without_manifest_is_scanned(tmp_path: Path) -> None:
    for i in range(3):
        save_episode(synthetic_episode(n_samples=150, seed=i), tmp_path / f"e{i}")
    ds = load_dataset(tmp_path)
    assert len(ds) == 3 and all(e["n_samples"] == 150 for e in ds.manifest)


def test_manifest_listing_missing_file_is_refused(tmp_path: Path) -> None:
    save_dataset([synthetic_episode(n_samples=150, seed=i) for i in range(2)], tmp_path)
    os.unlink(tmp_path / load_dataset(tmp_path).manifest[1]["file"])
    with pytest.raises(EpisodeFormatError, match=r"episodes\[1\]\.file"):
        load_dataset(tmp_path)


def test_saved_episode_bytes_are_a_function_of_its_content(tmp_path):
    """Two saves of the same episode are bitwise identical (safetensors orders its metadata randomly per process;
    the writer canonicalises the header) and still load."""
    from estimator.episodes import load_episode, save_episode
    from estimator.testing import synthetic_episode

    episode = synthetic_episode(n_samples=200, seed=3)
    blobs = [save_episode(episode, tmp_path / f"e{i}").read_bytes() for i in range(4)]
    assert all(b == blobs[0] for b in blobs[1:])
    n = int.from_bytes(blobs[0][:8], "little")
    header = json.loads(blobs[0][8:8 + n])
    assert list(header["__metadata__"]) == sorted(header["__metadata__"])
    loaded = load_episode(tmp_path / "e0.episode.safetensors")
    np.testing.assert_array_equal(loaded.q, episode.q)
