"""Single source of the package version (written into episode records and checkpoints)."""

from importlib import metadata

try:
    __version__ = metadata.version("fdn-env")
except metadata.PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.1.0"
