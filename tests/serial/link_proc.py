"""A host process that arms the board, starts the pump and then just stays (to be killed).

    python -m tests.serial.link_proc PORT DUTY
prints ARMED once the board is armed and running the pump.
"""
import sys
import threading

from worm_ros.pump_link import LinkConfig, PumpLink, State


def main() -> None:
    link = PumpLink(LinkConfig(port=sys.argv[1])).start()
    link.arm()
    link.set_output(float(sys.argv[2]), 0)
    if not link.wait_for(lambda: (link.latest()[0] is not None and
                                  link.latest()[0].state == State.ARMED and
                                  link.latest()[0].duty > 0), 10.0):
        sys.exit('board never armed')
    print('ARMED', flush=True)
    threading.Event().wait()


if __name__ == '__main__':
    main()
