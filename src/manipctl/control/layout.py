"""Deprecated: the old path of :mod:`manipctl.layout` (the layout types that robots and
laws share live below both).

Importing it warns once and forwards every name; it will be removed in a later release.
"""

from .._renamed import renamed

__getattr__ = renamed("control.layout", "layout")
