"""``python -m worm_sim``: see :mod:`worm_sim.cli`."""

import sys

from .cli import main

sys.exit(main(sys.argv[1:]))
