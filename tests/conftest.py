"""Shared test setup.

``MUJOCO_GL=egl`` is set before anything imports MuJoCo, so that headless rendering uses EGL instead of GLFW
(which aborts the process without a display). :func:`egl_available` probes rendering in a subprocess, so a
machine without offscreen OpenGL skips the rendering tests instead of crashing the test run.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

_PROBE = (
    "import mujoco\n"
    "m = mujoco.MjModel.from_xml_string(\"<mujoco><worldbody><geom size='1'/></worldbody></mujoco>\")\n"
    "r = mujoco.Renderer(m, 16, 16); d = mujoco.MjData(m); r.update_scene(d); r.render(); r.close()\n"
)


@functools.cache
def egl_available() -> bool:
    """True when MuJoCo can render offscreen here (checked once, in a subprocess)."""
    try:
        result = subprocess.run([sys.executable, "-c", _PROBE], env=dict(os.environ), capture_output=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return result.returncode == 0
