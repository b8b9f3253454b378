"""Deprecated: the old name of :mod:`manipctl.schemas` (one name per idea: ``schemas``).

Importing it warns once and forwards every name; it will be removed in a later release.
"""

import warnings

from . import schemas as _new

warnings.warn(
    "manipctl.formats is now manipctl.schemas (the old name will be removed in a later release)",
    DeprecationWarning,
    stacklevel=2,
)


def __getattr__(name: str):
    return getattr(_new, name)
