"""``python -m hansen_core``: see :mod:`hansen_core.cli`."""

import sys

from .cli import main

if __name__ == "__main__":  # not when a spawned worker process imports this module
    sys.exit(main())
