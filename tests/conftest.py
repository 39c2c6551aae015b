"""Shared test set-up: ROS isolation per test, an in-process ROS harness, and a guard that no
process outlives the test that started it.

Every test that touches ROS gets its own ``ROS_DOMAIN_ID`` (exported to child processes as
well) and discovery limited to this machine, so tests never see each other's nodes.
"""
from __future__ import annotations

import itertools
import os

import pytest

from tests import children

#: A test's own finalizers stop what it started; this is how long they may take to be obeyed.
EXIT_GRACE_S = 5.0

# Domain IDs 1..100 are spread over pytest processes by PID, then advanced per test.
_DOMAIN_IDS = itertools.count(1 + (os.getpid() % 10) * 10)

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')


@pytest.fixture
def ros_domain(monkeypatch) -> int:
    """A ROS domain of this test's own, also set in the environment for subprocesses."""
    domain_id = 1 + (next(_DOMAIN_IDS) - 1) % 100
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    return domain_id


@pytest.fixture
def ros(ros_domain):
    """An in-process ROS harness on this test's own domain."""
    from tests.ros.harness import RosHarness
    harness = RosHarness(ros_domain)
    yield harness
    harness.close()


def pytest_configure(config) -> None:
    children.become_subreaper()  # before any test starts a process


@pytest.fixture(autouse=True)
def no_process_left_behind(request):
    """Fail the test, and kill them, if processes it started (boards, nodes, bringups, or
    their orphans) are still alive once its own finalizers have run."""
    before = children.live_descendants()
    yield
    if children.wait_gone(children.live_descendants() - before, EXIT_GRACE_S):
        killed = children.kill_descendants(before, EXIT_GRACE_S)
        pytest.fail(f'{len(killed)} process(es) outlived the test (killed now): ' + '; '.join(
            f'pid {pid}: {cmd}' for pid, cmd in sorted(killed.items())), pytrace=False)


def pytest_sessionfinish(session, exitstatus) -> None:
    """Nothing the suite started may outlive it: kill what is left and fail the run."""
    killed = children.kill_descendants(set(), EXIT_GRACE_S)
    if killed:
        session.config.get_terminal_writer().line(
            'processes outlived the test session (killed now): ' + '; '.join(
                f'pid {pid}: {cmd}' for pid, cmd in sorted(killed.items())), red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    children.reap_zombies()
