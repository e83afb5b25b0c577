"""``python -m cubefilt_core``: the `cubefilt` command line."""

import sys

from .cli import main

sys.exit(main())
