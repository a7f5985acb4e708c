"""What a result was made with: the source tree's version and the machine and install it ran on.

Every committed figure is reproduced by its command "to the last digit" only on the same install and machine: the
simulator's contact and hydraulics are chaotic enough that a last-bit difference in a library's floating point (a
package upgrade, another CPU's SIMD path) grows into a different episode, and a torch training run sums in another
order with another thread count. Result files therefore record both halves, so a later run that differs can tell a
code change from an install or machine change (``docs/dev/regeneration.md``, "Reproducing to the last digit").

:func:`code_version` is the source tree; :func:`runtime` is the interpreter, machine, thread count and the versions
of the packages whose arithmetic the figures depend on.
"""

from __future__ import annotations

import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["NUMERIC_PACKAGES", "code_version", "cpu_model", "runtime"]

NUMERIC_PACKAGES: tuple[str, ...] = ("numpy", "scipy", "torch", "mujoco", "gymnasium", "stable-baselines3",
                                     "filterpy", "safetensors")
"""Distributions whose versions :func:`runtime` records: the ones that compute what the figures measure."""

_ROOT = Path(__file__).resolve().parents[1]


def _git(args: list[str], root: Path) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def code_version(root: str | Path | None = None) -> dict[str, Any]:
    """The package version and, when ``root`` (default: this source tree) is a git checkout, its commit,
    ``git describe --always --dirty --tags`` and whether tracked files have local changes (that describe's
    ``-dirty``)."""
    from estimator._version import __version__

    root = Path(root) if root is not None else _ROOT
    out: dict[str, Any] = {"package_version": __version__}
    if not (root / ".git").exists():
        return out
    commit = _git(["rev-parse", "HEAD"], root)
    if commit:
        out["git_commit"] = commit
        described = _git(["describe", "--always", "--dirty", "--tags"], root)
        if described:
            out["git_describe"] = described
            out["git_dirty"] = described.endswith("-dirty")
    return out


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`; ``"unknown"`` if neither
    says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def runtime(packages: tuple[str, ...] = NUMERIC_PACKAGES) -> dict[str, Any]:
    """The interpreter, platform, CPU model and core count, torch's intra-op thread count (if torch is installed)
    and the installed version of each of ``packages`` (those not installed are left out)."""
    versions: dict[str, str] = {}
    for name in packages:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    out: dict[str, Any] = {"python": platform.python_version(), "platform": platform.platform(),
                           "cpu": cpu_model(), "cpu_count": os.cpu_count(), "packages": versions}
    try:
        import torch
    except ImportError:
        return out
    out["torch_threads"] = int(torch.get_num_threads())
    return out
