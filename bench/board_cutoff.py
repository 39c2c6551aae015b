"""The board's cut-off at a pressure target (protocol version 2): the chamber's peak against
the target, on the host-built emulator and on the real .hex in simavr.

    .venv/bin/python bench/board_cutoff.py [--board emu|simavr|both] [--runs N]

For each board, target and duty it arms the board, sends the target with the pump command
(INFLATE), waits for the board to report the pump stopped there, and prints the peak of the
emulated chamber (its true pressure, not the board's reading) minus the target, and the
window docs/protocol.md derives for it. It prints numbers; the bounds are asserted by
tests/serial/test_pressure_target.py.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from tests.serial.board import WAIT_S, Board  # noqa: E402  (the tests' board launcher)
from tests.serial.test_pressure_target import cutoff_window_pa  # noqa: E402
from worm_ros.pump_link import LinkConfig, PumpLink, State  # noqa: E402
from worm_sim.vocabulary import Valve  # noqa: E402

CASES = ((3000, 0.8), (8000, 1.0))  # (target Pa, pump duty)


def peak_pa(kind: str, target_pa: int, duty: float, tty: pathlib.Path) -> float:
    """One inflation to the target; the chamber's peak pressure (Pa)."""
    board = Board(kind, tty)
    link = PumpLink(LinkConfig(port=str(board.link))).start()
    try:
        link.arm()
        armed = link.wait_for(lambda: link.latest()[0] is not None
                              and link.latest()[0].state == State.ARMED, WAIT_S)
        if not (armed and link.cuts_at_target):
            raise RuntimeError(f'{kind}: no version-2 session armed within {WAIT_S} s')
        board.control('pressure 0')  # the peak counts from here
        link.set_output(duty, Valve.CLOSED, target_pa)
        if not link.wait_for(lambda: link.stopped_at_target, WAIT_S):
            raise RuntimeError(f'{kind}: the board did not stop at {target_pa} Pa')
        return board.status()['peak']
    finally:
        link.close()
        board.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--board', choices=('emu', 'simavr', 'both'), default='both')
    parser.add_argument('--runs', type=int, default=3, help='inflations per case')
    args = parser.parse_args()
    if args.runs < 1:
        parser.error('--runs: must be at least 1')
    kinds = ('emu', 'simavr') if args.board == 'both' else (args.board,)
    print('board   target_pa duty  peak - target (Pa, per run)           window (Pa)')
    with tempfile.TemporaryDirectory() as tmp:
        for kind in kinds:
            for target_pa, duty in CASES:
                over = [peak_pa(kind, target_pa, duty, pathlib.Path(tmp) / f'tty{i}') - target_pa
                        for i in range(args.runs)]
                below, above = cutoff_window_pa(kind, duty)
                runs = ' '.join(f'{o:+.1f}' for o in over)
                print(f'{kind:7} {target_pa:9d} {duty:4.1f}  {runs:38} [{-round(below)}, +{round(above)}]'
                      f'  worst {max(over, key=abs) / target_pa:+.2%}')


if __name__ == '__main__':
    main()
