"""Benchmark of the pump-driver link over a pty: command round trips and telemetry rate.

    .venv/bin/python bench/serial_link.py [--board emu|simavr|both] [--samples N] [--seconds S]

For each board (the host-built firmware, and the real .hex in simavr with its UART timed at
115200 baud) it measures:
  - reply round trip: a command written -> its OK parsed (the link's own timing);
  - command -> telemetry: set_output() called -> first telemetry line showing the new duty,
    at the default 50 Hz and at the maximum 200 Hz telemetry rate;
  - sustained telemetry rate over S seconds at 50 and 200 Hz, with lines lost (uptime gaps).
It prints numbers; it asserts nothing.
"""
from __future__ import annotations

import argparse
import pathlib
import random
import statistics
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from tests.serial.board import Board  # noqa: E402  (the same board launcher as the tests)
from worm_ros.pump_link import LinkConfig, PumpLink, State  # noqa: E402


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def measure(kind: str, hz: int, samples: int, seconds: float) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        board = Board(kind, pathlib.Path(tmp) / 'tty')
        link = PumpLink(LinkConfig(port=str(board.link), telemetry_hz=hz)).start()
        try:
            link.arm()
            armed = link.wait_for(lambda: link.latest()[0] is not None and
                                  link.latest()[0].state == State.ARMED and link.ready, 10.0)
            if not armed:
                raise RuntimeError(f'{kind}: the board never armed')
            latencies = []
            rng = random.Random(1)
            for i in range(samples):
                # Commands at a random phase of the telemetry period, as a controller's would be.
                time.sleep(rng.uniform(0.0, 1.0 / hz))
                duty = 0.1 + 0.1 * (i % 2)
                permille = round(duty * 1000)
                start = time.perf_counter()
                link.set_output(duty, 1)
                if not link.wait_for(lambda: link.latest()[0].duty == permille, 2.0):
                    raise RuntimeError(f'{kind}: duty {permille} never reported')
                latencies.append(time.perf_counter() - start)
            stats0 = link.stats()
            first, _ = link.latest()
            time.sleep(seconds)  # the measurement window itself
            last, _ = link.latest()
            stats1 = link.stats()
            received = stats1['telemetry'] - stats0['telemetry']
            expected = (last.uptime_ms - first.uptime_ms) / (1000 // hz)
            return {'rtt_p50_ms': stats1['rtt_ms_p50'], 'rtt_p99_ms': stats1['rtt_ms_p99'],
                    'cmd_tlm_mean_ms': 1e3 * statistics.mean(latencies),
                    'cmd_tlm_p50_ms': 1e3 * pct(latencies, 0.5),
                    'cmd_tlm_p99_ms': 1e3 * pct(latencies, 0.99),
                    'tlm_hz': received / seconds,
                    'tlm_lost_pct': 100.0 * max(0.0, 1.0 - received / expected),
                    'link_faults': stats1['link_faults_cleared']}
        finally:
            link.safe_stop()
            link.close()
            board.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--board', choices=('emu', 'simavr', 'both'), default='both')
    parser.add_argument('--samples', type=int, default=200)
    parser.add_argument('--seconds', type=float, default=5.0)
    args = parser.parse_args()
    kinds = ('emu', 'simavr') if args.board == 'both' else (args.board,)
    print(f'{"board":7} {"tlm Hz":>6} | {"reply rtt ms p50/p99":>20} | '
          f'{"cmd->telemetry ms mean/p50/p99":>30} | {"telemetry /s":>12} {"lost %":>6} '
          f'{"watchdog trips":>14}')
    for kind in kinds:
        for hz in (50, 200):
            r = measure(kind, hz, args.samples, args.seconds)
            print(f'{kind:7} {hz:6d} | {r["rtt_p50_ms"]:9.2f} /{r["rtt_p99_ms"]:8.2f} | '
                  f'{r["cmd_tlm_mean_ms"]:9.2f} /{r["cmd_tlm_p50_ms"]:8.2f} /'
                  f'{r["cmd_tlm_p99_ms"]:8.2f} | {r["tlm_hz"]:12.1f} {r["tlm_lost_pct"]:6.2f} '
                  f'{r["link_faults"]:14d}',
                  flush=True)


if __name__ == '__main__':
    main()
