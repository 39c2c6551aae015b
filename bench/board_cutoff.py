"""The board's cut-off at a pressure target (protocol version 2): the chamber's peak against
the target, on the host-built emulator and on the real .hex in simavr.

    .venv/bin/python bench/board_cutoff.py [--board emu|simavr|both] [--runs N]

For each board, target and duty it arms the board, sends the target with the pump command
(INFLATE), waits for the board to report the pump stopped there, and prints the peak of the
emulated chamber (its true pressure) minus the target, with the window docs/protocol.md
derives for it, and the peak of the board's own reading (its telemetry, what the host and
the gait see) minus the target. It prints numbers; the bounds are asserted by
tests/serial/test_board_cutoff.py.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from tests.serial.board import WAIT_S, Board  # noqa: E402  (the tests' board launcher)
from tests.serial.test_board_cutoff import cutoff_window_pa  # noqa: E402
from worm_ros.pump_link import LinkConfig, PumpLink, State, codec  # noqa: E402
from worm_sim.vocabulary import Valve  # noqa: E402

CASES = ((3000, 0.8), (8000, 1.0))  # (target Pa, pump duty)
SETTLE_LINES = 10  # telemetry lines after the cut (50 Hz)


def stopped_since(lines: list[codec.Telemetry], target_pa: int) -> int:
    """How many telemetry lines show the pump stopped at ``target_pa``."""
    return sum(1 for t in lines if t.target_pa == target_pa and t.duty == 0)


def peaks_pa(kind: str, target_pa: int, duty: float, tty: pathlib.Path) -> tuple[float, int]:
    """One inflation to the target: the chamber's peak pressure and the board's peak reading
    (Pa)."""
    board = Board(kind, tty)
    lines: list[codec.Telemetry] = []
    link = PumpLink(LinkConfig(port=str(board.link)), on_telemetry=lines.append).start()
    try:
        link.arm()
        armed = link.wait_for(lambda: link.latest()[0] is not None
                              and link.latest()[0].state == State.ARMED, WAIT_S)
        if not (armed and link.cuts_at_target):
            raise RuntimeError(f'{kind}: no version-2 session armed within {WAIT_S} s')
        board.control('pressure 0')  # the peak counts from here
        link.set_output(duty, Valve.CLOSED, target_pa)
        # the cut, and 0.2 s of the reading settling after it (the pump off, the valve closed)
        if not link.wait_for(lambda: stopped_since(lines, target_pa) > SETTLE_LINES, WAIT_S):
            raise RuntimeError(f'{kind}: the board did not stop at {target_pa} Pa')
        return board.status()['peak'], max(t.pressure_pa for t in lines)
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
    print('board   target_pa duty  chamber peak - target (Pa, per run)  window (Pa)  worst   '
          'reading peak - target (Pa)')
    with tempfile.TemporaryDirectory() as tmp:
        for kind in kinds:
            for target_pa, duty in CASES:
                runs = [peaks_pa(kind, target_pa, duty, pathlib.Path(tmp) / f'tty{i}')
                        for i in range(args.runs)]
                over = [chamber - target_pa for chamber, _ in runs]
                below, above = cutoff_window_pa(kind, duty)
                chamber = ' '.join(f'{o:+.1f}' for o in over)
                read = ' '.join(f'{r - target_pa:+d}' for _, r in runs)
                print(f'{kind:7} {target_pa:9d} {duty:4.1f}  {chamber:36} '
                      f'[{-round(below)}, +{round(above)}]  {max(over, key=abs) / target_pa:+.2%}  '
                      f'{read}')


if __name__ == '__main__':
    main()
