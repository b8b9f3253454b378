"""Deprecated: the old name of :mod:`manipctl.filemodel` (one name per idea: ``filemodel``).

Importing it warns once and forwards every name; it will be removed in a later release.
"""

import warnings

from . import filemodel as _new

warnings.warn(
    "manipctl.fileformat is now manipctl.filemodel (the old name will be removed in a later release)",
    DeprecationWarning,
    stacklevel=2,
)


def __getattr__(name: str):
    return getattr(_new, name)
