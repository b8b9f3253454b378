"""The one bad-input error of manipctl.

Every check at the edges (constructors, ``simulate``, the scenario and sweep
loaders, the CLI) raises :class:`InputError` with one line that names the field
or argument and says what was expected, e.g. ``"Kp: expected a positive definite
matrix, smallest eigenvalue -1"``. It is a ``ValueError``, so ``except ValueError``
keeps working. The CLI prints it as one line and exits with code 2.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: the message is one line naming the field and what was expected."""


#: the historical names of the same error (scenario files, URDF files)
ScenarioError = InputError
UrdfError = InputError
