"""How long a reliable sample waits for its readers' acknowledgment, with and without the worm's
Fast DDS profile (``config/fastdds.xml``: a writer's heartbeat every 50 ms, not every 3 s).

    .venv/bin/python bench/dds_ack.py [--samples N] [--domain ID]

For each profile it starts a publisher process with two subscriber processes of its own, and
prints the seconds from ``publish`` to ``wait_for_all_acked`` returning (minimum, median,
maximum over N samples, 50 ms apart). That wait is what the valve controller does with its last
vent before its process ends (``EXIT_ACK_TIMEOUT_S``); a reader asks for a lost sample at the same
moment it acknowledges, so the figure is also how long a lost sample takes to come again.
It prints numbers; it asserts nothing.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

from worm_ros.config import config_dir
from worm_ros.runtime import DDS_PROFILE_ENVS

TOPIC = 'dds_ack_bench'
READERS = 2
WAIT_LIMIT_S = 10.0


def subscribe() -> None:
    """A reader of the bench's topic, until killed."""
    import rclpy
    from std_msgs.msg import String

    from worm_ros.qos import STATE_QOS
    rclpy.init()
    node = rclpy.create_node(f'dds_ack_reader_{os.getpid()}')
    node.create_subscription(String, TOPIC, lambda _: None, STATE_QOS)
    while True:
        rclpy.spin_once(node, timeout_sec=0.1)


def measure(samples: int) -> list[float]:
    """Seconds from publish to every reader's acknowledgment, for ``samples`` samples."""
    import rclpy
    from rclpy.duration import Duration
    from std_msgs.msg import String

    from worm_ros.qos import STATE_QOS
    rclpy.init()
    node = rclpy.create_node('dds_ack_writer')
    publisher = node.create_publisher(String, TOPIC, STATE_QOS)
    readers = [subprocess.Popen([sys.executable, __file__, '--subscribe']) for _ in range(READERS)]
    try:
        while publisher.get_subscription_count() < READERS:
            time.sleep(0.01)  # polling the match count, which has no event to wait on
        took = []
        for _ in range(samples):
            started = time.monotonic()
            publisher.publish(String(data='vent'))
            publisher.wait_for_all_acked(Duration(seconds=WAIT_LIMIT_S))
            took.append(time.monotonic() - started)
            time.sleep(0.05)  # the sample period: one sample unacknowledged at a time
        return took
    finally:
        for reader in readers:
            reader.kill()
            reader.wait()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=20)
    parser.add_argument('--domain', type=int, default=190, help='ROS_DOMAIN_ID of the runs')
    parser.add_argument('--measure', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--subscribe', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.subscribe:
        subscribe()
    if args.measure:
        print(' '.join(f'{s:.4f}' for s in measure(args.samples)))
        return 0
    if args.samples < 1:
        parser.error('--samples: must be at least 1')
    base = {k: v for k, v in os.environ.items() if k not in DDS_PROFILE_ENVS}
    base['ROS_DOMAIN_ID'] = str(args.domain)
    worm = dict(base)
    worm[DDS_PROFILE_ENVS[0]] = str(config_dir() / 'fastdds.xml')
    print(f'publish -> acknowledged by {READERS} readers, s (min / median / max of {args.samples})')
    for name, env in (("the worm's profile", worm), ("Fast DDS's defaults", base)):
        done = subprocess.run([sys.executable, __file__, '--measure', '--samples', str(args.samples)],
                              env=env, capture_output=True, text=True, timeout=600)
        if done.returncode != 0:
            raise SystemExit(f'dds_ack: {name} failed:\n{done.stderr[-2000:]}')
        took = [float(x) for x in done.stdout.split()]
        print(f'{name:>20}: {min(took):.3f} / {statistics.median(took):.3f} / {max(took):.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
