"""Headless MP4/GIF of a simulated episode (``fdn simulate --video``).

Runs ``Grinding-v0`` with the scripted operator and ``render_mode="rgb_array"``, keeps every k-th frame so the
clip plays in real time at ``fps``, and writes it with imageio: ``.mp4`` needs the ``imageio-ffmpeg`` package
(``pip install fdn-env[video]``), ``.gif`` needs only Pillow. Rendering is offscreen; on a machine without a
display set ``MUJOCO_GL=egl`` (the default this module sets when nothing else is chosen).
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

__all__ = ["record_episode_video", "write_frames"]


def write_frames(path: str | os.PathLike[str], frames: list, fps: float) -> Path:
    """Write (H, W, 3) uint8 ``frames`` to ``path`` (.mp4 or .gif) at ``fps`` frames per second."""
    import imageio.v3 as iio

    path = Path(path)
    suffix = path.suffix.lower()
    if not frames:
        raise ValueError(f"{path}: no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        iio.imwrite(path, frames, extension=".gif", duration=1000.0 / fps, loop=0)
    elif suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise RuntimeError(
                f"{path}: writing MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
                "or ask for a .gif"
            ) from None
        iio.imwrite(path, frames, extension=".mp4", fps=fps, codec="libx264", macro_block_size=8)
    else:
        raise ValueError(f"{path}: video must end in .mp4 or .gif, got {suffix!r}")
    return path


def record_episode_video(
    path: str | os.PathLike[str],
    session: str = "soft",
    seed: int = 0,
    seconds: float = 10.0,
    fps: float = 20.0,
    warmup_seconds: float = 0.0,
    width: int = 480,
    height: int = 360,
) -> Path:
    """Render ``seconds`` of an operator-driven episode (after ``warmup_seconds``) to ``path``; returns the path."""
    from fdn_env.envs.grinding_env import GrindingEnv

    env = GrindingEnv(
        session=session,
        episode_seconds=seconds,
        operator=True,
        warmup_seconds=warmup_seconds,
        render_mode="rgb_array",
        width=width,
        height=height,
    )
    try:
        env.reset(seed=seed)
        every = max(int(round(1.0 / (fps * env.dt))), 1)
        frames = [env.render()]
        zero = env.action_space.sample() * 0.0
        done, k = False, 0
        while not done:
            _, _, terminated, truncated, _ = env.step(zero)
            done = terminated or truncated
            k += 1
            if k % every == 0:
                frames.append(env.render())
    finally:
        env.close()
    return write_frames(path, frames, fps=1.0 / (every * env.dt))
