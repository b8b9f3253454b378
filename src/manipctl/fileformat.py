"""Deprecated: the old name of :mod:`manipctl.filemodel` (one name per idea: ``filemodel``).

Importing it warns once and forwards every name; it will be removed in a later release.
"""

from ._renamed import renamed

__getattr__ = renamed("fileformat", "filemodel")
