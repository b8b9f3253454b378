"""Deprecated: the old name of :mod:`manipctl.schemas` (one name per idea: ``schemas``).

Importing it warns once and forwards every name; it will be removed in a later release.
"""

from ._renamed import renamed

__getattr__ = renamed("formats", "schemas")
