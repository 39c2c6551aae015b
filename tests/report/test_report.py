"""The run report (``worm_report``) from bags written here without ROS: a twin crawling under the
gait sequencer (``tests.report.synthetic_run``): complete, beside hardware, with a deviation
topic, killed, still being recorded, unreadable, in sqlite3, under a namespace."""
import base64
import json
import os
import shutil
import subprocess
import sys
from io import BytesIO
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.image import imread
from rosbags.highlevel import AnyReader

from tests.report.html_tables import PageContents
from tests.report.synthetic_run import DEVIATION_TOPIC, crawl_messages, write_run
from worm_ros import report
from worm_ros.bag import STORAGE_PLUGINS, WORM_TOPICS, DurableWriter, worm_typestore
from worm_sim.gait import GaitConfig, Phase

ROOT = Path(__file__).resolve().parents[2]
CYCLES = 2


def make_run(tmp_path_factory, name: str, **kwargs) -> Path:
    run_dir = tmp_path_factory.mktemp('runs') / name
    write_run(run_dir, CYCLES, **kwargs)
    return run_dir


def report_contents(run_dir: Path) -> PageContents:
    path = report.write_report(run_dir)
    assert path == run_dir / 'report.html'
    return PageContents(path.read_text())


def bag_series(run_dir: Path, topic: str) -> tuple[np.ndarray, list]:
    """(receive times ns, messages) of ``topic``, read with rosbags apart from the report."""
    with AnyReader([run_dir / 'bag']) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        pairs = [(t, reader.deserialize(raw, c.msgtype))
                 for c, t, raw in reader.messages(connections)]
    return np.array([t for t, _ in pairs]), [m for _, m in pairs]


@pytest.fixture(scope='module')
def complete(tmp_path_factory):
    run_dir = make_run(tmp_path_factory, 'complete')
    return run_dir, report_contents(run_dir)


@pytest.fixture(scope='module')
def killed(tmp_path_factory):
    """A run whose bag writer SIGKILLed itself during cycle 2 of 3 (no summary.json)."""
    run_dir = tmp_path_factory.mktemp('runs') / 'killed'
    done = subprocess.run([sys.executable, '-m', 'tests.report.synthetic_run', str(run_dir),
                           '--cycles', '3', '--kill-after-cycle', '1'], cwd=ROOT,
                          env={**os.environ, 'PYTHONPATH': str(ROOT)}, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == -9, done.stderr
    return run_dir


def test_the_report_is_one_self_contained_file_with_its_plots_beside_it(complete):
    run_dir, page = complete
    text = (run_dir / 'report.html').read_text()
    for reference in ('http://', 'https://', '<script', '<link', 'url('):
        assert reference not in text
    assert page.headings[0] == 'Run report: complete'
    assert page.headings[1:] == ['Pressure, elongation and positions', 'Anchors', 'Cycles',
                                 'Measured against predicted', 'Settings', 'Node exit codes']
    assert page.banner == ''
    images = {image['id']: image['src'] for image in page.images}
    assert set(images) == {'report-crawl', 'report-anchors'}
    for name, source in images.items():
        prefix = 'data:image/png;base64,'
        assert source.startswith(prefix)
        assert base64.b64decode(source[len(prefix):]) == (run_dir / f'{name}.png').read_bytes()


def test_the_cycle_table_is_what_the_twin_did_in_each_cycle(complete):
    """Each row against the state the bag recorded between two cycle reports: displacement of
    the front, largest elongation, peak pressure, duration."""
    run_dir, page = complete
    table = page.table('cycles')
    assert table[0] == [label for _, label, _ in report.CYCLE_COLUMNS]
    rows = [dict(zip([key for key, _, _ in report.CYCLE_COLUMNS], row)) for row in table[1:-1]]
    assert [int(r['cycle']) for r in rows] == list(range(1, CYCLES + 1))
    t_state, states = bag_series(run_dir, '/worm/state')
    t_cycles, _ = bag_series(run_dir, '/worm/cycle')
    front = np.array([s.front_position for s in states])
    start_ns = t_state[0]
    for row, end_ns in zip(rows, t_cycles):
        within = (t_state > start_ns) & (t_state <= end_ns)
        at_start = np.flatnonzero(t_state == start_ns)[0]
        at_end = np.flatnonzero(t_state == end_ns)[0]
        expected = {
            'displacement_mm': (front[at_end] - front[at_start]) * 1e3,
            'elongation_mm': max(s.elongation for s, w in zip(states, within) if w) * 1e3,
            'peak_pressure_kpa': max(s.pressure for s, w in zip(states, within) if w) * 1e-3,
            'duration_s': (end_ns - start_ns) * 1e-9}
        for key, value in expected.items():
            assert float(row[key]) == pytest.approx(value, abs=6e-4), key
        start_ns = end_ns
    total = table[-1]
    assert total[0] == 'total'
    assert float(total[1]) == pytest.approx(sum(float(r['displacement_mm']) for r in rows),
                                            abs=2e-3)


def test_phase_bands_follow_the_gait_and_its_pressure_rules(complete):
    """Four bands a cycle, in the crawl's order; inflation ends at the target, deflation at the
    vent pressure (the gait's transitions)."""
    run_dir, _ = complete
    run = report.load_run(run_dir)
    spans = report.phase_spans(run)
    assert [p for *_, p in spans] == [Phase.INFLATING, Phase.ELONGATED, Phase.DEFLATING,
                                      Phase.CONTRACTED] * CYCLES
    state = run.series['worm/state']
    pressure = state.values('pressure')
    config = GaitConfig()
    for start, end, phase in spans:
        assert end > start
        at_end = pressure[np.searchsorted(state.t_s, end)]
        if phase == Phase.INFLATING:
            assert at_end >= config.target_pressure_pa
        if phase == Phase.DEFLATING:
            assert at_end <= config.vent_pressure_pa


def colour_mask(pixels: np.ndarray, rgb) -> np.ndarray:
    return np.all(np.abs(pixels - np.asarray(rgb)) < 0.02, axis=-1)


def anchor_pixels(t_s: np.ndarray, front_slipping) -> np.ndarray:
    """The anchor plot (RGB) of a front released and a rear engaged all along."""
    states = [SimpleNamespace(front_anchor=0, rear_anchor=1, front_slipping=front_slipping(t),
                              rear_slipping=False) for t in t_s]
    run = report.Run(Path('hand-made'), None, {'worm/state': report.Series(t_s, states)})
    return imread(BytesIO(report.anchor_plot(run)))[..., :3]


def test_the_anchor_timeline_marks_slipping_where_and_when_an_end_slips():
    """Over 4 s, the front slips from 1 s to 2 s and the rear holds: the slipping marks cover
    the second quarter of the time axis, on the front's row (the upper one)."""
    t_s = np.arange(0.0, 4.0 + 1e-9, 0.01)
    pixels = anchor_pixels(t_s, lambda t: 1.0 <= t < 2.0)
    bars = colour_mask(pixels, report.ENGAGED_RGB) | colour_mask(pixels, report.RELEASED_RGB)
    slipping = colour_mask(pixels, report.SLIPPING_RGB)
    # the rows the bars span (the legend's swatches lie below the axes)
    rows = np.flatnonzero(bars.sum(axis=1) > bars.shape[1] // 2)
    bars, slipping = bars[rows], slipping[rows]
    columns = np.flatnonzero(bars.mean(axis=0) > 0.5)  # not the labels' anti-aliasing
    axis_start, axis_width = columns[0], columns[-1] + 1 - columns[0]
    marked = np.flatnonzero(slipping.any(axis=0))
    assert (marked[0] - axis_start) / axis_width == pytest.approx(0.25, abs=0.01)
    assert (marked[-1] + 1 - marked[0]) / axis_width == pytest.approx(0.25, abs=0.01)
    assert np.flatnonzero(slipping.any(axis=1)).max() < len(rows) / 2, 'on the front\'s row'
    never = anchor_pixels(t_s, lambda t: False)
    assert not colour_mask(never, report.SLIPPING_RGB)[rows].any()


def test_stretches_of_a_flag_hold_until_the_next_sample():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert report.stretches(t, np.array([False, True, True, False, False])) == [(1.0, 2.0)]
    assert report.stretches(t, np.array([True, False, False, True, True])) == [(0.0, 1.0),
                                                                                (3.0, 1.0)]
    assert report.stretches(t, np.zeros(5, bool)) == []


def test_settings_and_exit_codes_come_from_the_summary(complete):
    run_dir, page = complete
    summary = json.loads((run_dir / 'summary.json').read_text())
    settings = dict(page.table('settings')[1:])
    for key, value in summary['settings'].items():
        assert settings[key] == (f'{value:.3f}' if isinstance(value, float) else str(value))
    codes = {row[0]: row[1] for row in page.table('exit-codes')[1:]}
    assert codes == {name: str(code) for name, code in summary['node_exit_codes'].items()}


def test_a_sim_run_says_no_shadow_twin_ran(complete):
    run_dir, _ = complete
    rows, text = report.shadow_comparison(report.load_run(run_dir))
    assert rows == [] and 'No shadow twin ran' in text and 'backend was sim' in text


def test_a_shadow_twin_beside_hardware_is_measured_against_predicted(tmp_path_factory):
    """A board reading 10 % above the twin: the deviation is 0.1 of the twin's pressure."""
    run_dir = make_run(tmp_path_factory, 'shadow', backend='serial', measured_gain=1.1)
    page = report_contents(run_dir)
    _, states = bag_series(run_dir, '/worm/state')
    predicted = np.array([s.pressure for s in states])
    [header, row] = page.table('shadow')
    assert header == ['quantity', 'RMS', 'largest |deviation|']
    assert float(row[1]) == pytest.approx(np.sqrt(np.mean((0.1 * predicted) ** 2)), rel=1e-3)
    assert float(row[2]) == pytest.approx(0.1 * predicted.max(), rel=1e-3)
    assert 'report-shadow' in {image['id'] for image in page.images}


def test_a_published_deviation_topic_is_shown_field_by_field(tmp_path_factory):
    run_dir = make_run(tmp_path_factory, 'deviation', measured_gain=1.2, deviation=True)
    run = report.load_run(run_dir)
    rows, text = report.shadow_comparison(run)
    assert DEVIATION_TOPIC in text
    assert [r['quantity'] for r in rows] == ['pressure_pa', 'elongation_m']
    predicted = run.series['worm/state'].values('pressure')
    assert rows[0]['rms'] == pytest.approx(np.sqrt(np.mean((0.2 * predicted) ** 2)))
    assert rows[1]['max_abs'] == 0.0


@pytest.mark.parametrize('storage, namespace, summary', [
    ('sqlite3', '/', True), ('mcap', '/r1', True), ('mcap', '/r1', False)])
def test_sqlite3_bags_and_namespaced_robots_give_the_same_table(complete, tmp_path, storage,
                                                                namespace, summary):
    """The same crawl in the other storage, or under a namespace (known from summary.json or,
    without one, from the bag's topic names), gives the same cycle table."""
    run_dir = tmp_path / 'run'
    write_run(run_dir, CYCLES, storage=storage, namespace=namespace)
    if not summary:
        (run_dir / 'summary.json').unlink()
    page = report_contents(run_dir)
    assert page.table('cycles') == complete[1].table('cycles')
    assert '/worm/state: no messages' not in page.banner


def test_a_killed_recorder_still_gives_a_report_naming_what_is_missing(killed):
    bag_bytes = (killed / 'bag' / 'bag.mcap').read_bytes()
    page = report_contents(killed)
    banner = page.banner
    assert 'summary.json: missing' in banner
    assert 'the bag was not closed' in banner and 'dropping the last' in banner
    assert 'cycles: 1 of the 3 requested completed' in banner
    assert (killed / 'bag' / 'bag.mcap').read_bytes() == bag_bytes, 'the bag must not change'
    assert {image['id'] for image in page.images} == {'report-crawl', 'report-anchors'}
    assert [row[0] for row in page.table('cycles')[1:]] == ['1', 'total']


def test_a_summary_with_more_cycles_than_the_bag_and_a_killed_node_is_named(killed, tmp_path):
    run_dir = tmp_path / 'run'
    shutil.copytree(killed, run_dir)
    rows = [{'cycle': n} for n in (1, 2, 3)]
    (run_dir / 'summary.json').write_text(json.dumps({
        'run': 'run', 'settings': {'cycles': 3, 'backend': 'sim'}, 'cycles': rows,
        'interrupted': False, 'reason': 'completed',
        'node_exit_codes': {'worm_recorder': -9, 'worm_sim_node': 1},
        'nodes_killed': ['worm_recorder']}))
    banner = '\n'.join(report.load_run(run_dir).missing)
    assert 'the bag holds 1 of the 3 cycle reports bringup received' in banner
    assert 'worm_recorder did not stop in time and was killed' in banner
    assert 'worm_sim_node exited with status 1' in banner
    assert 'summary.json' not in banner


@pytest.mark.parametrize('cycles, named', [(2, True), (0, False)])
def test_a_signal_is_named_unless_it_ended_a_serving_bringup(complete, tmp_path, cycles, named):
    """``--cycles 0`` serves until a signal: then the signal is its normal end."""
    run_dir = tmp_path / 'run'
    shutil.copytree(complete[0], run_dir)
    summary = json.loads((run_dir / 'summary.json').read_text())
    summary['settings']['cycles'] = cycles
    summary.update(interrupted=True, reason='SIGINT', signals=['SIGINT'])
    (run_dir / 'summary.json').write_text(json.dumps(summary))
    missing = report.load_run(run_dir).missing
    assert ('the run did not complete: SIGINT' in missing) is named


def test_a_bag_without_any_readable_record_gives_a_report_from_the_summary(complete, tmp_path):
    run_dir = tmp_path / 'run'
    shutil.copytree(complete[0], run_dir)
    (run_dir / 'bag' / 'bag.mcap').write_bytes(b'not an mcap file')
    page = report_contents(run_dir)
    assert 'the bag is unreadable' in page.banner and '/worm/state: no messages' in page.banner
    assert page.images == []
    assert len(page.table('cycles')) == 1 + CYCLES + 1, 'the cycles of summary.json'


def test_a_summary_of_the_wrong_shape_is_named_and_the_rest_is_shown(complete, tmp_path):
    run_dir = tmp_path / 'run'
    shutil.copytree(complete[0], run_dir)
    summary = json.loads((run_dir / 'summary.json').read_text())
    summary.update(settings=['not', 'an', 'object'], cycles=[1, 2], node_exit_codes=3)
    (run_dir / 'summary.json').write_text(json.dumps(summary))
    run = report.load_run(run_dir)
    for key, kind in (('settings', 'object'), ('cycles', 'array of objects'),
                      ('node_exit_codes', 'object')):
        assert f'summary.json: {key} is not a JSON {kind}: ignored' in run.missing
    assert len(run.cycles()[0]) == CYCLES, 'the cycles of the bag'
    assert report.render(run, tmp_path).count('<img class="plot"') == 2
    (run_dir / 'summary.json').write_text('[1, 2]')
    assert 'summary.json: not a JSON object: ignored' in report.load_run(run_dir).missing
    (run_dir / 'summary.json').write_text('{"cut short')
    assert any(m.startswith('summary.json: unreadable') for m in report.load_run(run_dir).missing)


def test_a_bag_still_being_recorded_is_reported_as_far_as_it_is_flushed(tmp_path):
    typestore = worm_typestore()
    writer = DurableWriter(tmp_path / 'live' / 'bag', STORAGE_PLUGINS['mcap'])
    writer.open()
    try:
        state = writer.add_connection('/worm/state', WORM_TOPICS['worm/state'],
                                      typestore=typestore)
        written = 0
        for topic, t_ns, msg in crawl_messages(typestore, 'flat', 1):
            if topic == 'worm/state':
                writer.write(state, t_ns, typestore.serialize_cdr(msg, state.msgtype))
                written += 1
        writer.flush()
        run = report.load_run(tmp_path / 'live')
    finally:
        writer.close()
    assert any('the recorder is still writing the bag' in m for m in run.missing)
    assert not any('killed' in m for m in run.missing)
    assert len(run.series['worm/state'].messages) == written


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'worm_ros.report', *argv], cwd=ROOT,
                          env={**os.environ, 'PYTHONPATH': str(ROOT)}, capture_output=True,
                          text=True, timeout=120)


def test_the_command_prints_the_report_path(complete, tmp_path):
    run_dir = tmp_path / 'run'
    shutil.copytree(complete[0], run_dir)
    (run_dir / 'report.html').unlink()
    done = run_cli(str(run_dir))
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(run_dir / 'report.html')
    assert (run_dir / 'report.html').is_file()


@pytest.mark.parametrize('case, message', [
    ('missing', 'no such run folder'), ('file', 'no such run folder'),
    ('no_bag', 'no bag folder (bag/)')])
def test_bad_input_exits_2_with_a_message_and_no_traceback(tmp_path, case, message):
    path = tmp_path / case
    if case == 'file':
        path.write_text('x')
    if case == 'no_bag':
        path.mkdir()
        (path / 'summary.json').write_text('{}')
    done = run_cli(str(path))
    assert done.returncode == 2
    assert done.stderr.startswith(f'worm_report: {path}: {message}')
    assert 'Traceback' not in done.stderr
    assert not (path / 'report.html').exists() if path.is_dir() else True


def test_bringup_writes_the_report_and_prints_its_path(complete, tmp_path, capsys):
    from worm_ros import bringup

    assert bringup.parse_args(['--cycles', '1', '--report']).report
    assert not bringup.parse_args(['--cycles', '1']).report
    run_dir = tmp_path / 'run'
    shutil.copytree(complete[0], run_dir)
    assert bringup.write_run_report(run_dir) == 0
    assert capsys.readouterr().out == f'report: {(run_dir / "report.html").resolve()}\n'
    assert bringup.write_run_report(tmp_path / 'nothing') == 1
    assert 'worm_bringup: no report: ' in capsys.readouterr().err
