"""The README's calibration examples, each a plant 20-50 % off the twin's defaults in its
pneumatics, recorded as from the serial backend (pressure only), calibrated.

    PYTHONPATH=. python scripts/calibration_example.py OUT_DIR            # the twin as the plant
    PYTHONPATH=. python scripts/calibration_example.py OUT_DIR --board [--hold-s S]

The first writes OUT_DIR/bag (the twin's bag of a hidden plant: an 8 s leak-down hold, two
cycles) and OUT_DIR/plant.yaml (+ .json, .png), and prints the recovered-parameter table. The
second runs ``worm_bringup --backend serial`` against ``wormpump-emu --plant chamber`` with the
same hidden pneumatics (two cycles with the holds of tests/serial/test_calibration_loop.py, 8 s),
calibrates that bag into OUT_DIR/board.yaml (+ .json, .png) at the plant's step, then crawls
three cycles with the shadow loading the overlay, and prints the recovered parameters against
the board's with their standard errors, and the shadow's RMS deviation on the new cycles with
the defaults (replayed) and with the overlay (live). ``--hold-s`` sets the holds of the
calibration crawl (to see what a shorter leak-down leaves of the leak); its bag stays in
OUT_DIR/runs/calibration/bag for ``python -m worm_sim calibrate`` with other options.
"""
import sys
from pathlib import Path

from tests.sim.test_calibration import LEAK_DOWN_S, PNEUMATIC_FACTORS, _hidden
from worm_sim import cli

out = Path(sys.argv[1])
scene, truth = _hidden(PNEUMATIC_FACTORS)
if '--board' not in sys.argv[2:]:
    from tests.sim.bags import twin_bag
    twin_bag(out / "bag", scene, cycles=2, backend="serial", hold_s=LEAK_DOWN_S)
    cli.main(["calibrate", "--bag", str(out / "bag"), "--out", str(out / "plant.yaml"), "--json"])
    sys.exit(0)

import json  # noqa: E402  (the board example's own imports)

from tests.ros.test_bringup import read_bag as read_messages  # noqa: E402
from tests.serial.board import Board  # noqa: E402
from tests.serial.test_calibration_loop import (EMULATOR_OPTIONS, HOLD_S, PLANT_STEP_S,  # noqa: E402
                                                SETTLE_S, crawl, rms)
from tests.sim.test_shadow import _replay  # noqa: E402
from worm_sim.recording import read_bag  # noqa: E402
from worm_sim.shadow import Shadow  # noqa: E402

out.mkdir(parents=True, exist_ok=True)
board = Board('emu', out / 'tty', '--plant', 'chamber',
              *[arg for key, value in truth.items() for arg in (EMULATOR_OPTIONS[key], repr(value))])
try:
    hold_s = float(sys.argv[sys.argv.index('--hold-s') + 1]) if '--hold-s' in sys.argv else HOLD_S
    done, _, bag = crawl(board, out, 'calibration', 2, hold_s)
    if done.returncode:
        sys.exit(f'the calibration crawl failed:\n{done.stderr[-2000:]}')
    overlay = out / 'board.yaml'
    cli.main(["calibrate", "--bag", str(bag), "--out", str(overlay),
              "--max-step-s", repr(PLANT_STEP_S)])
    report = json.loads(overlay.with_suffix('.json').read_text())
    fitted, errors = report['fitted'], report['relative_standard_errors']
    delay_s = fitted.get('command_delay_s', 0.0)
    done, _, bag = crawl(board, out, 'shadowed', 3, SETTLE_S,
                         f"worm_shadow:scene_overrides:=['@{overlay.resolve()}']",
                         f'worm_shadow:command_delay_s:={delay_s}')
    if done.returncode:
        sys.exit(f'the shadowed crawl failed:\n{done.stderr[-2000:]}')
finally:
    board.close()
live = rms([d.deviation for d in read_messages(bag)['/worm/shadow/deviation']])
default = rms([r.deviation_pa for r in _replay(Shadow('flat'), read_bag(bag))])
print('| parameter | board | recovered | error | std err |\n|---|---|---|---|---|')
for key, value in truth.items():
    got = fitted.get(key)
    print(f'| {key} | {value:.4g} | ' + (f'{got:.4g} | {(got / value - 1) * 100:+.1f} % | '
                                         f'{errors[key] * 100:.1f} % |' if got is not None else
                                         f'not identifiable: {report["unidentifiable"][key]} | | |'))
print(f'shadow RMS deviation over three new cycles: {default:.0f} Pa with the defaults, '
      f'{live:.0f} Pa with the overlay ({default / live:.1f}x less)')
