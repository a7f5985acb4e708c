"""fdn-env: a Gymnasium environment for a vibration-rich hydraulic grinding manipulator.

Importing the package registers ``fdn_env/Grinding-v0`` (MuJoCo simulation) and ``fdn_env/GrindingReplay-v0``
(replay of recorded episodes).
"""

from estimator._version import __version__

__all__ = ["__version__"]

try:
    from fdn_env.registration import register_envs as _register_envs
except ImportError:  # pragma: no cover - during bootstrap, before the env modules exist
    _register_envs = None

if _register_envs is not None:
    _register_envs()
