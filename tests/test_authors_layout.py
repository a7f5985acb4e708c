"""Tests for the FDN authors' npy layout reader and writer (fdn_env/authors_layout.py)."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.episodes import EpisodeFormatError
from fdn_env.authors_layout import (
    AUTHORS_FOLDERS,
    AuthorsDataset,
    is_authors_layout,
    list_authors_episodes,
    load_authors_episode,
    write_authors_episode,
)


def _arrays(n: int, seed: int, with_dp: bool = True) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    q0 = np.tile(rng.uniform(-1, 1, 6), (n, 1))
    dq = np.cumsum(rng.normal(0, 1e-3, (n, 6)), axis=0)
    arrays = {
        "dq": dq,
        "q0": q0,
        "ft": rng.normal(0, 50, (n, 6)),
        "qvel": rng.normal(0, 0.1, (n, 6)),
        "qacc": rng.normal(0, 1.0, (n, 6)),
    }
    if with_dp:
        arrays["dp"] = rng.normal(0, 1e6, (n, 6))
    return arrays


@pytest.fixture()
def layout(tmp_path):
    root = tmp_path / "processed"
    a = _arrays(2500, 0)
    b = _arrays(800, 1, with_dp=False)
    write_authors_episode(root, "Ground_1st_Test_3_20220716", a)
    write_authors_episode(root, "Ground_2nd_Test_5_20221020", b)
    return root, a, b


def test_writer_produces_float32_files_in_the_published_folders(layout):
    root, a, _ = layout
    for field, folder in AUTHORS_FOLDERS.items():
        path = root / folder / "Ground_1st_Test_3_20220716.npy"
        assert path.is_file(), field
        arr = np.load(path)
        assert arr.dtype == np.float32 and arr.shape == (2500, 6)
    assert not (root / "npy_jtorque6" / "Ground_2nd_Test_5_20221020.npy").exists()
    assert is_authors_layout(root)
    assert list_authors_episodes(root) == ["Ground_1st_Test_3_20220716", "Ground_2nd_Test_5_20221020"]


def test_load_reconstructs_q_u_and_wrench(layout):
    root, a, _ = layout
    ep = load_authors_episode(root, "Ground_1st_Test_3_20220716")
    f32 = {k: v.astype(np.float32).astype(np.float64) for k, v in a.items()}
    np.testing.assert_allclose(ep.q, f32["dq"] + f32["q0"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ep.u, f32["dp"])
    np.testing.assert_array_equal(ep.wrench_raw, f32["ft"])
    np.testing.assert_array_equal(ep.extras["qvel"], f32["qvel"])
    np.testing.assert_array_equal(ep.extras["qacc"], f32["qacc"])
    np.testing.assert_array_equal(ep.sensor_rotation[123], np.eye(3))
    assert ep.n_samples == 2500 and ep.n_joints == 6
    np.testing.assert_allclose(np.diff(ep.t), 0.01)
    assert ep.metadata["session"] == "soft"
    assert ep.metadata["static_window_s"] == [10.0, 20.0]
    assert ep.metadata["u_available"] is True
    assert ep.name == "Ground_1st_Test_3_20220716"


def test_missing_jtorque_gives_zero_u_and_clipped_static_window(layout):
    root, _, _ = layout
    ep = load_authors_episode(root, "Ground_2nd_Test_5_20221020")
    assert ep.metadata["session"] == "stiff"
    assert ep.metadata["u_available"] is False
    assert np.all(ep.u == 0.0)
    # the authors' [70, 80] s window lies beyond this 8 s episode -> the first second
    assert ep.metadata["static_window_s"] == [0.0, 1.0]


def test_dataset_interface(layout):
    root, _, _ = layout
    ds = AuthorsDataset(root)
    assert len(ds) == 2
    assert ds.names == ["Ground_1st_Test_3_20220716", "Ground_2nd_Test_5_20221020"]
    assert [m["n_samples"] for m in ds.manifest] == [2500, 800]
    assert ds.index_of("Ground_2nd_Test_5_20221020") == 1
    assert ds[1].n_samples == 800
    assert [e.n_samples for e in ds] == [2500, 800]
    with pytest.raises(KeyError, match="no episode named"):
        ds.index_of("nope")


def test_row_mismatch_names_the_file_and_field(layout):
    root, _, _ = layout
    np.save(root / "npy_ft" / "Ground_1st_Test_3_20220716.npy", np.zeros((2499, 6), np.float32))
    with pytest.raises(EpisodeFormatError, match=r"npy_ft.*'ft'.*2500 rows"):
        load_authors_episode(root, "Ground_1st_Test_3_20220716")


def test_non_finite_and_bad_shape_are_rejected(layout):
    root, a, _ = layout
    bad = a["dq"].astype(np.float32)
    bad[7, 2] = np.nan
    np.save(root / "npy_jointpos6" / "Ground_1st_Test_3_20220716.npy", bad)
    with pytest.raises(EpisodeFormatError, match="row 7"):
        load_authors_episode(root, "Ground_1st_Test_3_20220716")
    np.save(root / "npy_jointpos6" / "Ground_1st_Test_3_20220716.npy", np.zeros((10, 5), np.float32))
    with pytest.raises(EpisodeFormatError, match=r"\(N, 6\)"):
        load_authors_episode(root, "Ground_1st_Test_3_20220716")


def test_missing_required_folder_or_file(tmp_path, layout):
    root, _, _ = layout
    with pytest.raises(FileNotFoundError, match=r"npy_jointpos6.*'dq' is missing"):
        load_authors_episode(root, "Ground_9th_Test")
    (root / "npy_ft" / "Ground_2nd_Test_5_20221020.npy").unlink()
    with pytest.raises(FileNotFoundError, match=r"npy_ft.*'ft' is missing"):
        load_authors_episode(root, "Ground_2nd_Test_5_20221020")
    assert list_authors_episodes(root) == ["Ground_1st_Test_3_20220716"]
    assert not is_authors_layout(tmp_path)
    with pytest.raises(FileNotFoundError, match="missing folders"):
        list_authors_episodes(tmp_path)


def test_writer_validates_its_input(tmp_path):
    with pytest.raises(ValueError, match="missing fields"):
        write_authors_episode(tmp_path, "x", {"dq": np.zeros((3, 6))})
    with pytest.raises(ValueError, match=r"must be \(N, 6\)"):
        write_authors_episode(tmp_path, "x", {"dq": np.zeros((3, 6)), "q0": np.zeros((3, 6)), "ft": np.zeros(3)})
