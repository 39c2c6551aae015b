"""``worm_ros.priority``: every thread of the controller, and those it starts later, at the
priority asked for, or a reason why not."""
import json
import os
import subprocess
import sys

import pytest

from worm_ros import priority

# Run in a process of its own: the test process keeps its priority.
PROBE = """
import json, os, threading
from worm_ros.priority import raise_priority
started = threading.Event()
before = threading.Thread(target=started.wait, daemon=True)
before.start()
refused = raise_priority({niceness})
after = threading.Thread(target=started.wait, daemon=True)
after.start()
nice = {{tid: os.getpriority(os.PRIO_PROCESS, int(tid)) for tid in os.listdir('/proc/self/task')}}
started.set()
print(json.dumps({{'refused': refused, 'nice': list(nice.values())}}))
"""


@pytest.mark.skipif(os.geteuid() != 0, reason='lowering a nice value needs root or CAP_SYS_NICE')
def test_every_thread_before_and_after_takes_the_priority():
    done = subprocess.run([sys.executable, '-c', PROBE.format(niceness=-3)],
                          capture_output=True, text=True, check=True)
    result = json.loads(done.stdout)
    assert result['refused'] is None
    assert len(result['nice']) >= 3 and set(result['nice']) == {-3}


def test_without_the_capability_the_priority_is_kept_and_the_reason_given(monkeypatch):
    def refuse(which, who, value):
        raise PermissionError(1, 'Operation not permitted')

    monkeypatch.setattr(priority.os, 'setpriority', refuse)
    reason = priority.raise_priority(-10)
    assert reason is not None and 'CAP_SYS_NICE' in reason and 'kept nice' in reason


def test_a_priority_already_higher_is_left_alone(monkeypatch):
    monkeypatch.setattr(priority.os, 'getpriority', lambda which, who: -15)
    monkeypatch.setattr(priority.os, 'setpriority',
                        lambda *args: pytest.fail('lowered a priority already higher'))
    assert priority.raise_priority(-10) is None


@pytest.mark.parametrize('niceness', [-21, 20])
def test_a_niceness_out_of_range_is_refused_by_name(niceness):
    with pytest.raises(ValueError, match='niceness'):
        priority.raise_priority(niceness)
