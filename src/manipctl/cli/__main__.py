"""``python -m manipctl.cli``: the same as the ``manipctl`` command."""

import sys

from . import main

sys.exit(main())
