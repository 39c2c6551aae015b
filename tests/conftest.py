"""Shared test set-up: ROS isolation per test, an in-process ROS harness, and a guard that no
process outlives the test that started it.

Every test that touches ROS gets its own ``ROS_DOMAIN_ID`` (exported to child processes as
well) and discovery limited to this machine, so tests never see each other's nodes, not even
those of another test session running beside this one: a domain is claimed with a lock file.
"""
from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
from pathlib import Path

import pytest

from tests import children
from worm_ros.runtime import use_dds_profile

#: A test's own finalizers stop what it started; this is how long they may take to be obeyed.
EXIT_GRACE_S = 5.0

DOMAIN_IDS = range(1, 101)
# Each session starts at a point of its own and goes round, so consecutive tests never reuse a
# domain whose participants may still be leaving.
_NEXT_DOMAIN = itertools.count(os.getpid() % len(DOMAIN_IDS))
_LOCK_DIR = Path(tempfile.gettempdir()) / 'worm-ros-test-domains'

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
use_dds_profile()  # the harness's probe, and every process a test starts, as the nodes do


def _claim_domain():
    """(domain id, open lock file) of a domain no other test session holds."""
    _LOCK_DIR.mkdir(exist_ok=True)
    for _ in DOMAIN_IDS:
        domain_id = DOMAIN_IDS[next(_NEXT_DOMAIN) % len(DOMAIN_IDS)]
        lock = open(_LOCK_DIR / f'{domain_id}.lock', 'w')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        return domain_id, lock
    raise RuntimeError(f'every ROS domain {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1} is held by '
                       f'another test session (locks in {_LOCK_DIR})')


@pytest.fixture
def ros_domain(monkeypatch) -> int:
    """A ROS domain of this test's own, also set in the environment for subprocesses."""
    domain_id, lock = _claim_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    yield domain_id
    lock.close()  # releases the claim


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
