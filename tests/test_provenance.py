"""Result files name the source tree, machine and package versions they were made with (estimator.provenance)."""

from __future__ import annotations

import json
import re
import subprocess
from importlib import metadata
from pathlib import Path

import pytest
import torch

from estimator.provenance import NUMERIC_PACKAGES, code_version, runtime

REPO = Path(__file__).resolve().parents[1]


def test_runtime_names_the_installed_versions_and_the_thread_count_in_use():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = runtime()
    finally:
        torch.set_num_threads(before)
    assert one["torch_threads"] == 1  # the count that decides a training run's summation order
    assert one["packages"]["numpy"] == metadata.version("numpy") and one["packages"]["torch"] == torch.__version__
    assert set(one["packages"]) <= set(NUMERIC_PACKAGES) and one["cpu"] and one["cpu_count"] >= 1
    json.dumps(one)  # it goes into JSON result files as it is


def test_runtime_leaves_out_packages_that_are_not_installed():
    out = runtime(("numpy", "no-such-distribution-fdn-env"))
    assert set(out["packages"]) == {"numpy"}


@pytest.mark.skipif(not (REPO / ".git").exists(), reason="not a git checkout")
def test_code_version_of_a_git_checkout_names_its_commit():
    out = code_version(REPO)
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True)
    assert out["git_commit"] == head.stdout.strip() and re.fullmatch(r"[0-9a-f]{40}", out["git_commit"])
    assert isinstance(out["git_dirty"], bool) and out["package_version"]


def test_code_version_outside_a_checkout_has_the_package_version_only(tmp_path):
    assert set(code_version(tmp_path)) == {"package_version"}
