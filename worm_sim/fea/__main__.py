"""``python -m worm_sim.fea ...``: the same as ``python -m worm_sim fea ...``."""

import sys

from .cli import main

sys.exit(main(sys.argv[1:]))
