"""gazemimic: human-like robot gaze from human and non-human stimuli (Vahedi et al.)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gazemimic")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0"
