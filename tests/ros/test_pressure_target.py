"""The pump stops at the target where the pressure is sampled, at any real-time factor: the
peak of every cycle is within 1 % of the target, free-running, however late the messages."""
import json
import subprocess

import pytest

from tests.ros.test_bringup import bringup, read_bag

pytestmark = pytest.mark.ros
TARGET_KPA = 3.0


@pytest.mark.parametrize('factor', ['1', '5', '20'])  # 20: this machine reaches about 2
def test_every_peak_is_within_one_percent_of_the_target(ros_domain, tmp_path, factor):
    done = subprocess.run(bringup(tmp_path, '--cycles', '2', '--real-time-factor', factor),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / 'run' / 'summary.json').read_text())
    peaks = [c['peak_pressure_kpa'] for c in summary['cycles']]
    bag = read_bag(tmp_path / 'run' / 'bag')
    assert len(peaks) == 2 and all(abs(p / TARGET_KPA - 1.0) < 0.01 for p in peaks), \
        (peaks, summary['achieved_real_time_factor'], what_cut_the_pump(bag), done.stderr[-3000:])
    # What the twin itself went through, not only what the gait sampled.
    assert max(m.pressure for m in bag['/worm/state']) < 1.01 * TARGET_KPA * 1e3
    statuses = bag['/worm/pump_status']
    assert any(m.target_reached for m in statuses)
    assert all(m.plant_cuts_at_target for m in statuses)
    assert {m.target_pressure for m in bag['/worm/valve_command'] if m.action == 1} == \
        {TARGET_KPA * 1e3}


def what_cut_the_pump(bag) -> dict:
    """What a failing peak needs explained: the twin's own pressure peaks between vents, its
    watchdog's vents, the controller's faults and the cut-offs it reported."""
    peaks, peak = [], 0.0
    for state in bag['/worm/state']:
        if state.pressure > 1000.0:
            peak = max(peak, state.pressure)
        elif state.pressure < 200.0 and peak:
            peaks.append(round(peak, 1))
            peak = 0.0
    return {'twin peaks Pa': peaks,
            'twin watchdog vents': sum(s.actuator_timeout for s in bag['/worm/state']),
            'controller faults': sorted({s.fault_text for s in bag['/worm/pump_status'] if s.fault}),
            'cut-offs reported': sum(s.pump_cut_at_target for s in bag['/worm/state'])}
