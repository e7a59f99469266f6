"""``python -m hansen_core``: see :mod:`hansen_core.cli`."""

import sys

from .cli import main

sys.exit(main())
