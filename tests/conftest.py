"""Shared test set-up: ROS isolation per test, and an in-process ROS harness.

Every test that touches ROS gets its own ``ROS_DOMAIN_ID`` (exported to child processes as
well) and discovery limited to this machine, so tests never see each other's nodes.
"""
from __future__ import annotations

import itertools
import os

import pytest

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
