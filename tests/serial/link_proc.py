"""A host process that arms the board, starts the pump and then just stays (to be killed).

    python -m tests.serial.link_proc PORT DUTY [--process]
prints ARMED once the board is armed and running the pump. With ``--process`` the link runs in
a process of its own (``LinkProcess``): the line is ``ARMED <pid of the link process>``, and
this owner goes on commanding the same output, as a live node does.
"""
import sys
import threading

from worm_ros.pump_link import LinkConfig, PumpLink, State
from worm_ros.pump_link.process import KEEPALIVE_S, LinkProcess


def main() -> None:
    port, duty, in_process = sys.argv[1], float(sys.argv[2]), '--process' in sys.argv[3:]
    link = (LinkProcess if in_process else PumpLink)(LinkConfig(port=port)).start()
    link.arm()
    link.set_output(duty, 0)
    if not link.wait_for(lambda: (link.latest()[0] is not None and
                                  link.latest()[0].state == State.ARMED and
                                  link.latest()[0].duty > 0), 10.0):
        sys.exit('board never armed')
    print(f'ARMED {link.pid}' if in_process else 'ARMED', flush=True)
    forever = threading.Event()
    while in_process and not forever.wait(KEEPALIVE_S / 2):
        link.set_output(duty, 0)
    forever.wait()


if __name__ == '__main__':
    main()
