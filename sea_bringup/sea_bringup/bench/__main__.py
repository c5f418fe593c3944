"""``python -m sea_bringup.bench``: the same as ``sea_bench``."""

import sys

from .cli import main

sys.exit(main())
