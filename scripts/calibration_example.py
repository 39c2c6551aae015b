"""The README's calibration example: a bag of a hidden plant (the pneumatics 20-50 % off the
twin's defaults, recorded as from the serial backend: pressure only), calibrated.

    PYTHONPATH=. python scripts/calibration_example.py OUT_DIR

writes OUT_DIR/bag, OUT_DIR/plant.yaml (+ .json, .png) and prints the recovered-parameter table.
"""
import sys
from pathlib import Path

from tests.sim.bags import twin_bag
from tests.sim.test_calibration import PNEUMATIC_FACTORS, _hidden
from worm_sim import cli

out = Path(sys.argv[1])
scene, truth = _hidden(PNEUMATIC_FACTORS)
twin_bag(out / "bag", scene, cycles=2, backend="serial", hold_s=3.0)
cli.main(["calibrate", "--bag", str(out / "bag"), "--out", str(out / "plant.yaml"), "--json"])
