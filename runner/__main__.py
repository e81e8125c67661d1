"""``python -m fmuloop.runner`` is the ``fmuloop`` command."""
import sys

from .cli import main

sys.exit(main())
