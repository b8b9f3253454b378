"""The old names of renamed modules: importing one warns once and forwards."""

import importlib
import warnings


def renamed(old: str, new: str):
    """Warn that ``manipctl.<old>`` is now ``manipctl.<new>`` (once, at the old
    module's import) and return the ``__getattr__`` that forwards every name."""
    warnings.warn(
        f"manipctl.{old} is now manipctl.{new} (the old name will be removed in a later release)",
        DeprecationWarning,
        stacklevel=3,  # where the old module is imported
    )
    target = importlib.import_module(f"manipctl.{new}")

    def forward(name: str):
        return getattr(target, name)

    return forward
