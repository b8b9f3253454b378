"""``python -m manipctl.cli``: the same as the ``manipctl`` command."""

import sys

from . import console

sys.exit(console())
