"""skyaware-sched: schedule EPRV observations around solar contamination.

Importing the package configures astropy for offline use (see :mod:`skyaware_sched._offline`).
"""
from . import _offline  # noqa: F401  (side effect: offline astropy configuration)
from .errors import InputError

__version__ = "0.1.0"

__all__ = ["InputError", "__version__"]
