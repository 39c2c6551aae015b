"""The twin learns from the robot (issue 13), on the serial backend against the emulated board.

The board's plant is the twin's pneumatics in the twin's L2 body (``wormpump-emu --plant
chamber``, firmware/host/plant.c) with its flow, volume, orifice and leak 20-50 % off the twin's
defaults. A bag of a crawl with long holds is calibrated with ``python -m worm_sim calibrate``;
the fill's and the vent's ratios to the chamber's capacity come back within 5 % of the board's;
a new
crawl's shadow twin, given the
overlay, deviates at least ten times less than a shadow with the defaults would on the same run
(the issue's 10x); and a leak opened in the board's chamber mid-crawl makes the shadow report
WARN and then ERROR, which aborts the crawl of a gait manager told to.

What the fit needs of the bag and of the twin (README, "From the emulated board"): holds of
:data:`HOLD_S`, in which the leak lowers the stuck chamber's pressure by several of the
board's 54 Pa counts (a 3 s hold: two, and the leak came out 25 % low); the board's reading
filter modelled (calibrate does for a serial bag: 3 ms); and the replay at the plant's own step
(:data:`PLANT_STEP_S`), since the L2 tier's stick-slip of a stuck hold depends on its step (at
the default 2 ms the rest volume came out 15-17 % off).
"""
from __future__ import annotations

import json
import subprocess
import sys
import threading

import numpy as np
import pytest
from worm_msgs.msg import ShadowDeviation

from tests.ros.test_bringup import read_bag as read_messages
from tests.serial.board import BUILD, ROOT, build
from tests.sim.test_calibration import PNEUMATIC_FACTORS, _hidden
from tests.sim.test_shadow import _replay
from worm_sim import load_scene
from worm_sim.recording import read_bag
from worm_sim.shadow import Shadow

pytestmark = pytest.mark.ros
#: the emulator's option for each calibrated key (SI, as the scene's)
EMULATOR_OPTIONS = {'pneumatics.pump_free_flow_m3_s': '--flow',
                    'pneumatics.chamber_volume_m3': '--volume',
                    'pneumatics.orifice_diameter_m': '--orifice',
                    'pneumatics.leak_m3_per_s_pa': '--leak'}
#: s each ELONGATED and CONTRACTED phase lasts: long holds let the leak show in the bag
HOLD_S = 8.0
#: s the emulator's chamber plant steps (firmware/host/plant.c: ten steps per 1 ms tick)
PLANT_STEP_S = 1e-4
#: s a settled phase may last beyond its settle time before the gait manager faults it
PHASE_MARGIN_S = 5.0
#: s of a settled phase in the crawls that are only watched
SETTLE_S = 0.6
#: s of a settled phase in the leak's crawl: the pump outruns a leak while it inflates, and the
#: hold shows it (the pressure falls by 78 % in 1.5 s)
LEAK_HOLD_S = 1.5


def chamber_board(make_board, values: dict | None = None):
    options = [arg for key, value in (values or {}).items()
               for arg in (EMULATOR_OPTIONS[key], repr(value))]
    return make_board('emu', '--plant', 'chamber', *options)


def crawl(board, tmp_path, name: str, cycles: int, settle_s: float, *node_args: str):
    """``worm_bringup --backend serial`` on ``board``; returns (exit status, summary, bag)."""
    timeouts = [f'worm_gait_manager:{phase}_timeout_s:={settle_s + PHASE_MARGIN_S}'
                for phase in ('elongated', 'contracted')]
    args = [arg for node_arg in (*timeouts, *node_args) for arg in ('--node-arg', node_arg)]
    done = subprocess.run(
        [sys.executable, '-m', 'worm_ros.bringup', '--cycles', str(cycles), '--backend', 'serial',
         '--node-arg', f'worm_valve_controller:serial_port:={board.link}',
         '--node-arg', f'worm_gait_manager:sensorless_settle_time_s:={settle_s}', *args,
         '--runs-dir', str(tmp_path / 'runs'), '--run-name', name],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    run = tmp_path / 'runs' / name
    summary = json.loads((run / 'summary.json').read_text())
    return done, summary, run / 'bag'


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def capacity_m3(values: dict, scene_name: str = 'flat') -> float:
    """The chamber's air capacity [m^3] while its bellows follow the pressure freely:
    ``V0 + pa A c`` (the rest volume of ``values`` or the scene's, and the scene's bellows)."""
    scene = load_scene(scene_name)
    bellows, pneumatics = scene.effects['bellows'], scene.effects['pneumatics']
    volume = values.get('pneumatics.chamber_volume_m3', pneumatics['chamber_volume_m3'])
    return volume + (pneumatics['atmosphere_pa'] * bellows['effective_area_m2']
                     * bellows['count'] * bellows['compliance_m_per_pa'])


def what_the_pressure_says(values: dict) -> dict:
    """The ratios a pressure trace of moving bellows identifies: {the fill's, the vent's}."""
    scene = load_scene('flat').effects['pneumatics']
    capacity = capacity_m3(values)
    flow = values.get('pneumatics.pump_free_flow_m3_s', scene['pump_free_flow_m3_s'])
    orifice = values.get('pneumatics.orifice_diameter_m', scene['orifice_diameter_m'])
    return {'flow / capacity': flow / capacity, 'orifice area / capacity': orifice ** 2 / capacity}


def test_a_bag_of_the_board_calibrates_the_shadow(ros_domain, make_board, tmp_path):
    _, truth = _hidden(PNEUMATIC_FACTORS)
    board = chamber_board(make_board, truth)
    done, summary, bag = crawl(board, tmp_path, 'calibration', 2, HOLD_S)
    assert done.returncode == 0, done.stderr[-3000:]

    out = tmp_path / 'calib' / 'plant.yaml'
    fit = subprocess.run([sys.executable, '-m', 'worm_sim', 'calibrate', '--bag', str(bag),
                          '--out', str(out), '--max-step-s', repr(PLANT_STEP_S), '--json'],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert fit.returncode == 0, fit.stderr[-3000:]
    report = json.loads(fit.stdout)
    # The fit's own residual: 8-32x lower in clean runs, where the fit ends along the flow-volume
    # valley varies; the shadow's 10x below is the measure.
    assert report['rms_after']['pressure'] <= report['rms_before']['pressure'] / 5.0, report
    assert set(truth) <= set(report['fitted']), report['unidentifiable']
    fitted = {key: report['fitted'][key] for key in truth}
    # What the bag tells whatever the host's load: the two ratios of the fill and the vent.
    recovered, board_says = what_the_pressure_says(fitted), what_the_pressure_says(truth)
    for name, value in recovered.items():
        assert value == pytest.approx(board_says[name], rel=0.05), (name, fitted, truth)
    # Not asserted: each parameter alone. The flow and the rest volume, and with them the leak,
    # slide together along the valley of the fit (correlation ~0.92-0.95): within 7 % of the
    # board's in most bags, but in one `make test` on an idle machine flow +25 %, volume
    # +101 % and leak +27 % (reported 7.9 %), the ratios above still within 5 % (README).

    delay_s = report['fitted'].get('command_delay_s', 0.0)
    done, summary, bag = crawl(board, tmp_path, 'shadowed', 3, SETTLE_S,
                               f"worm_shadow:scene_overrides:=['@{out}']",
                               f'worm_shadow:command_delay_s:={max(delay_s, 0.0)}')
    assert done.returncode == 0, done.stderr[-3000:]
    live = [d.deviation for d in read_messages(bag)['/worm/shadow/deviation']]
    default = _replay(Shadow('flat'), read_bag(bag))
    assert len(live) > 100 and len(default) > 100
    assert rms(live) <= rms([r.deviation_pa for r in default]) / 10.0, \
        (rms(live), rms([r.deviation_pa for r in default]))


def test_a_leak_in_the_board_raises_warn_then_error_and_aborts_the_crawl(
        ros_domain, make_board, tmp_path):
    """The thresholds sit above what a loaded machine makes of a healthy plant (beside two busy
    loops, when the readings were stamped at the control step, a default shadow reached ERROR
    with no leak; they are stamped at the board's sample now, and the thresholds were kept),
    and the leak far above them."""
    board = chamber_board(make_board)        # the twin's own plant: the shadow agrees at first

    def open_leak_after_two_inflations() -> None:
        board.wait_line(lambda line: sum(' INFLATE ' in l for l in board.lines) >= 2, 120.0)
        board.control('leak 1')             # the sealed chamber now empties in 1 s, not 100 s
    threading.Thread(target=open_leak_after_two_inflations, daemon=True).start()
    done, summary, bag = crawl(board, tmp_path, 'leak', 20, LEAK_HOLD_S,
                               'worm_gait_manager:abort_on_shadow_error:=true',
                               'worm_shadow:warn_rms_pa:=250.0', 'worm_shadow:error_rms_pa:=500.0')
    assert done.returncode != 0 and 'shadow twin ERROR' in summary['reason'], summary['reason']
    assert 1 <= len(summary['cycles']) < 20
    levels = [d.level for d in read_messages(bag)['/worm/shadow/deviation']]
    first_warn, first_error = levels.index(ShadowDeviation.WARN), levels.index(ShadowDeviation.ERROR)
    assert set(levels[:first_warn]) == {ShadowDeviation.OK} and first_warn < first_error
    status = board.status()                  # the crawl's end left the board venting
    assert status['duty'] == 0 and status['vent'] == 1, status


@pytest.mark.parametrize('args, message', [
    (['--plant', 'lung'], '--plant: lumped or chamber'),
    (['--flow', '1e-5'], '--flow: not an option of the lumped plant'),
    (['--plant', 'chamber', '--vent-tau', '0.2'], '--vent-tau: not an option of the chamber plant'),
    (['--plant', 'chamber', '--volume', '0'], '--volume: 0 is not a positive number'),
    (['--plant', 'chamber', '--orifice', 'nan'], '--orifice: nan is not a non-negative number'),
    (['--plant', 'chamber', '--leak', '1e-11', '--leak-tau', '3'], 'give one leak, not both')])
def test_bad_plant_options_are_refused_by_name(tmp_path, args, message):
    build('emu')
    done = subprocess.run([str(BUILD / 'wormpump-emu'), '--link', str(tmp_path / 'tty'), *args],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert not (tmp_path / 'tty').exists()
