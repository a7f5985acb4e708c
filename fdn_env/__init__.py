"""fdn-env: a Gymnasium environment for a vibration-rich hydraulic grinding manipulator.

Importing the package registers ``fdn_env/Grinding-v0`` (MuJoCo simulation) and ``fdn_env/GrindingReplay-v0``
(replay of recorded episodes).
"""

from estimator._version import __version__
from fdn_env.registration import register_envs

__all__ = ["__version__", "register_envs"]

register_envs()
