"""worm_report: a run's report for the browser, from its bag and ``summary.json``.

    worm_report runs/<run>       (or python -m worm_ros.report runs/<run>)

writes ``runs/<run>/report.html``, one self-contained file (no scripts, the plots embedded as
PNG) that opens offline, and the plots beside it as ``report-*.png``:

- pressure, elongation, and front and rear positions against time, with the four phases of the
  gait as coloured bands and the target pressure as a line (``report-crawl.png``);
- the anchor states of both extremes as a timeline, slipping marked (``report-anchors.png``);
- the per-cycle table: displacement, elongation, peak pressure, duration, back-slip;
- the run's settings and the nodes' exit codes;
- measured against predicted where a shadow twin ran (``report-shadow.png``): the deviations a
  ``/worm/shadow/deviation`` topic publishes, or else, with a hardware backend, the pressure the
  board measured (``/worm/pump_status``) against the one the twin predicted (``/worm/state``).

Times are ROS times at reception (sim time under bringup), counted from the bag's first
message. The bag is never modified: it is read from a copy, which ``worm_ros.bag_repair``
finishes first when the recorder was killed. A partial run (no ``summary.json``, a bag that
was not closed, a topic without messages, fewer cycles than asked) still gets a report, with a
banner naming what is missing. Exit status: 0 written; 2 bad input (not a run folder, no bag
folder), with a message naming it.
"""
from __future__ import annotations

import argparse
import base64
import html
import json
import shutil
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.errors import ReaderError

from worm_ros import topics
from worm_ros.bag import BagInUseError, cycle_record, lock_bag, unlock_bag
from worm_ros.bag_repair import BagRepairError, repair
from worm_sim.gait import Phase, cycle_in_display_units

REPORT_NAME = 'report.html'
#: The shadow twin's deviation from the measured robot, when a node publishes it.
SHADOW_DEVIATION = 'worm/shadow/deviation'
#: Phase band colours (the crawl's phases 1 to 4; IDLE gets none).
PHASE_COLOURS = {Phase.INFLATING: '#f4a582', Phase.ELONGATED: '#fddbc7',
                 Phase.DEFLATING: '#92c5de', Phase.CONTRACTED: '#d1e5f0'}
#: Anchor timeline colours (RGB, 0..1): pad engaged, released (on the casing), slipping.
ENGAGED_RGB, RELEASED_RGB, SLIPPING_RGB = (0.17, 0.43, 0.25), (0.73, 0.73, 0.73), (0.84, 0.1, 0.11)
#: Topics the report draws from, and what their absence takes away.
NEEDED = {topics.STATE: 'no pressure, elongation, positions or anchors',
          topics.GAIT: 'no phases or target pressure',
          topics.CYCLE: 'no cycle reports from the bag',
          topics.PUMP_STATUS: 'no measured pressure'}
CYCLE_COLUMNS = (('cycle', 'cycle', '{:d}'), ('displacement_mm', 'displacement mm', '{:.3f}'),
                 ('elongation_mm', 'elongation mm', '{:.3f}'),
                 ('peak_pressure_kpa', 'peak pressure kPa', '{:.3f}'),
                 ('duration_s', 'duration s', '{:.3f}'),
                 ('backslip_extension_mm', 'back-slip, rear, extension mm', '{:.3f}'),
                 ('backslip_contraction_mm', 'back-slip, front, contraction mm', '{:.3f}'))


class RunError(ValueError):
    """The path is not a run folder with a bag; the message says why."""


@dataclass
class Series:
    """The messages of one topic: receive times (s from the run's start) and the messages."""

    t_s: np.ndarray
    messages: list

    def values(self, name: str) -> np.ndarray:
        return np.array([getattr(m, name) for m in self.messages], dtype=float)


@dataclass
class Run:
    """What a run folder holds, and what it lacks (``missing``, for the banner)."""

    path: Path
    summary: dict | None
    series: dict[str, Series] = field(default_factory=dict)  # by relative topic name
    missing: list[str] = field(default_factory=list)

    @property
    def settings(self) -> dict:
        return (self.summary or {}).get('settings') or {}

    def cycles(self) -> tuple[list[dict], str]:
        """The completed cycles in display units, and where they come from."""
        if topics.CYCLE in self.series:
            return ([cycle_in_display_units(cycle_record(m))
                     for m in self.series[topics.CYCLE].messages], 'the bag\'s /worm/cycle')
        rows = (self.summary or {}).get('cycles') or []
        return rows, 'summary.json (the bag has no cycle reports)'

    def cycles_requested(self) -> int | None:
        """The cycles the crawl asked for: the settings, else the gait's goal."""
        if self.settings.get('cycles'):
            return int(self.settings['cycles'])
        if topics.GAIT in self.series:
            return int(max(m.cycles_goal for m in self.series[topics.GAIT].messages)) or None
        return None


def _relative(topic: str, namespace: str) -> str:
    """``topic`` relative to ``namespace`` (``/r1/worm/state`` -> ``worm/state``)."""
    prefix = namespace.rstrip('/') + '/'
    return topic[len(prefix):] if topic.startswith(prefix) else topic.lstrip('/')


def _bag_namespace(names: list[str]) -> str:
    """The robot's namespace, from the bag's own topic names: the prefix of its state topic
    (``/r1/worm/state`` -> ``/r1``); ``/`` when there is none."""
    for name in names:
        if name.endswith('/' + topics.STATE):
            return name[:-len(topics.STATE)].rstrip('/') or '/'
    return '/'


def _read_bag(bag: Path, namespace: str | None, missing: list[str]) -> dict[str, Series]:
    """Every topic of ``bag`` (read from a finished copy) by its name relative to
    ``namespace`` (None: found from the bag); the damage found goes to ``missing``. Raises
    BagRepairError (or ReaderError) when nothing is readable."""
    try:
        unlock_bag(lock_bag(bag))
        recording = False
    except BagInUseError:
        recording = True
        missing.append('the recorder is still writing the bag: the report shows what it had '
                       'flushed to disk')
    with tempfile.TemporaryDirectory(prefix='worm-report-') as tmp:
        copy = Path(tmp) / 'bag'
        shutil.copytree(bag, copy)
        repaired = repair(copy)
        if repaired.repaired and not recording:
            lost = (f', dropping the last {repaired.dropped_bytes} B a crash cut short'
                    if repaired.dropped_bytes else '')
            missing.append(f'the bag was not closed (its recorder was killed): read after '
                           f'finishing a copy{lost}; the messages after its last flush are lost')
        raw: dict[str, tuple[list[int], list]] = {}
        with AnyReader([copy]) as reader:
            if namespace is None:
                namespace = _bag_namespace([c.topic for c in reader.connections])
            for connection, t_ns, data in reader.messages():
                times, messages = raw.setdefault(_relative(connection.topic, namespace),
                                                 ([], []))
                times.append(t_ns)
                messages.append(reader.deserialize(data, connection.msgtype))
    if not raw:
        return {}
    start_ns = min(times[0] for times, _ in raw.values())
    return {topic: Series((np.array(times) - start_ns) * 1e-9, messages)
            for topic, (times, messages) in raw.items()}


def load_run(path: Path | str) -> Run:
    """Read the run folder ``path``; RunError when it is not one or has no bag folder."""
    path = Path(path)
    if not path.is_dir():
        raise RunError(f'{path}: no such run folder')
    summary, missing = None, []
    try:
        summary = json.loads((path / 'summary.json').read_text())
    except FileNotFoundError:
        missing.append('summary.json: missing (bringup did not finish): settings, exit codes '
                       'and the requested cycles are unknown')
    except (OSError, ValueError) as error:
        missing.append(f'summary.json: unreadable ({error})')
    if summary is not None:
        summary = _checked_summary(summary, missing)
    bag = path / ((summary or {}).get('bag') or 'bag')
    if not bag.is_dir():
        raise RunError(f'{path}: no bag folder ({bag.name}/); worm_report takes a run folder '
                       'of worm_bringup (runs/<run>)')
    run = Run(path, summary, missing=missing)
    try:
        run.series = _read_bag(bag, run.settings.get('namespace'), missing)
    except (BagRepairError, ReaderError, OSError) as error:
        missing.append(f'the bag is unreadable ({error}): only summary.json is shown')
    for topic, what in NEEDED.items():
        if topic not in run.series:
            missing.append(f'/{topic}: no messages in the bag, so {what}')
    _check_completeness(run)
    return run


#: The types of the summary.json entries the report reads.
SUMMARY_TYPES = {'settings': dict, 'cycles': list, 'node_exit_codes': dict, 'nodes_killed': list,
                 'result': dict, 'signals': list}


def _checked_summary(summary, missing: list[str]) -> dict | None:
    """``summary`` without the entries of another type than bringup writes (each named in
    ``missing``); None if it is not a JSON object."""
    if not isinstance(summary, dict):
        missing.append('summary.json: not a JSON object: ignored')
        return None
    for key, kind in SUMMARY_TYPES.items():
        value = summary.get(key)
        if value is not None and not (isinstance(value, kind) and (
                key != 'cycles' or all(isinstance(row, dict) for row in value))):
            shape = ('array' if kind is list else 'object') + (
                ' of objects' if key == 'cycles' else '')
            missing.append(f'summary.json: {key} is not a JSON {shape}: ignored')
            del summary[key]
    return summary


def _check_completeness(run: Run) -> None:
    """Banner lines for cycles, nodes and an end that are not what a complete run has."""
    rows, _ = run.cycles()
    requested = run.cycles_requested()
    if requested and len(rows) < requested:
        run.missing.append(f'cycles: {len(rows)} of the {requested} requested completed')
    summary = run.summary or {}
    received = len(summary.get('cycles') or [])
    if topics.CYCLE in run.series and received > len(rows):
        run.missing.append(f'cycles: the bag holds {len(rows)} of the {received} cycle reports '
                           'bringup received')
    serving = run.settings.get('cycles') == 0  # --cycles 0 serves until a signal stops it
    if (summary.get('reason') not in (None, 'completed')
            and not (serving and summary.get('interrupted'))):
        run.missing.append(f'the run did not complete: {summary.get("reason")}')
    killed = summary.get('nodes_killed') or []
    for name in killed:
        run.missing.append(f'{name} did not stop in time and was killed')
    for name, code in (summary.get('node_exit_codes') or {}).items():
        if code and name not in killed:
            run.missing.append(f'{name} exited with status {code}')


# --- plots -------------------------------------------------------------------------------


def phase_spans(run: Run) -> list[tuple[float, float, Phase]]:
    """(start s, end s, phase) of every stretch of one gait phase."""
    gait = run.series.get(topics.GAIT)
    if gait is None:
        return []
    phases = gait.values('phase').astype(int)
    spans, start = [], 0
    for i in range(1, len(phases) + 1):
        if i == len(phases) or phases[i] != phases[start]:
            end = gait.t_s[i] if i < len(phases) else gait.t_s[-1]
            if phases[start] in PHASE_COLOURS:
                spans.append((gait.t_s[start], end, Phase(phases[start])))
            start = i
    return spans


def _shade_phases(ax, spans) -> None:
    for start, end, phase in spans:
        ax.axvspan(start, end, color=PHASE_COLOURS[phase], lw=0, zorder=0)


def _phase_legend(fig, spans) -> None:
    from matplotlib.patches import Patch

    shown = sorted({phase for *_, phase in spans})
    if shown:
        fig.legend([Patch(color=PHASE_COLOURS[p]) for p in shown],
                   [f'{p.value} {p.name.lower()}' for p in shown], loc='upper center',
                   ncol=len(shown), frameon=False, fontsize=9)


def _png(fig) -> bytes:
    """The figure as PNG bytes; the figure is closed."""
    import matplotlib.pyplot as plt

    out = BytesIO()
    fig.savefig(out, format='png', dpi=100)
    plt.close(fig)
    return out.getvalue()


def crawl_plot(run: Run) -> bytes | None:
    """Pressure (with the target), elongation, and front and rear positions against time."""
    state = run.series.get(topics.STATE)
    if state is None:
        return None
    import matplotlib.pyplot as plt

    spans = phase_spans(run)
    fig, (pressure, elongation, position) = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    pressure.plot(state.t_s, state.values('pressure') * 1e-3, color='C3', label='chamber (twin)')
    gait = run.series.get(topics.GAIT)
    if gait is not None:
        pressure.step(gait.t_s, gait.values('target_pressure') * 1e-3, where='post', color='k',
                      ls='--', lw=1, label='target')
    elif run.settings.get('pressure_kpa'):
        pressure.axhline(run.settings['pressure_kpa'], color='k', ls='--', lw=1, label='target')
    pump = run.series.get(topics.PUMP_STATUS)
    if pump is not None and run.settings.get('backend', 'sim') != 'sim':
        pressure.plot(pump.t_s, pump.values('pressure') * 1e-3, color='C0', lw=1,
                      label='measured (pump status)')
    pressure.margins(y=0.15)  # headroom for the cycle labels above the target line
    pressure.set_ylabel('pressure [kPa gauge]')
    pressure.set_title('Pressure')
    pressure.legend(loc='upper left', fontsize=8, framealpha=0.9)
    elongation.plot(state.t_s, state.values('elongation') * 1e3, color='C2')
    elongation.set_ylabel('elongation [mm]')
    elongation.set_title('Elongation')
    front, rear = state.values('front_position'), state.values('rear_position')
    position.plot(state.t_s, (front - front[0]) * 1e3, color='C1',
                  label=f'front (from x = {front[0] * 1e3:.1f} mm)')
    position.plot(state.t_s, (rear - rear[0]) * 1e3, color='C4',
                  label=f'rear (from x = {rear[0] * 1e3:.1f} mm)')
    position.set_ylabel('world x - start [mm]')
    position.set_xlabel('time [s] since the first message')
    position.set_title('Front and rear positions')
    position.legend(loc='upper left', fontsize=8)
    cycles = run.series.get(topics.CYCLE)
    for ax in (pressure, elongation, position):
        _shade_phases(ax, spans)
        ax.grid(True, alpha=0.3)
        for t, msg in zip(cycles.t_s, cycles.messages) if cycles else ():
            ax.axvline(t, color='grey', lw=0.8)
    for t, msg in zip(cycles.t_s, cycles.messages) if cycles else ():
        pressure.annotate(f'cycle {msg.cycle} ', (t, 0.97), xycoords=('data', 'axes fraction'),
                          ha='right', va='top', fontsize=8)
    _phase_legend(fig, spans)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return _png(fig)


def stretches(t_s: np.ndarray, flags: np.ndarray) -> list[tuple[float, float]]:
    """(start, width) of each stretch where ``flags`` holds, for ``broken_barh``."""
    spans, start = [], None
    for i, flag in enumerate(flags):
        if flag and start is None:
            start = i
        if start is not None and (not flag or i == len(flags) - 1):
            end = t_s[i] if not flag else t_s[-1]
            spans.append((t_s[start], max(end - t_s[start], 1e-3)))
            start = None
    return spans


def anchor_plot(run: Run) -> bytes | None:
    """Engaged and released stretches of both extremes, slipping marked over them."""
    state = run.series.get(topics.STATE)
    if state is None:
        return None
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(11, 2.8))
    _shade_phases(ax, phase_spans(run))
    for row, end in enumerate(('rear', 'front')):
        engaged = state.values(f'{end}_anchor') > 0
        slipping = state.values(f'{end}_slipping') > 0
        ax.broken_barh(stretches(state.t_s, ~engaged), (row + 0.1, 0.8), color=RELEASED_RGB)
        ax.broken_barh(stretches(state.t_s, engaged), (row + 0.1, 0.8), color=ENGAGED_RGB)
        ax.broken_barh(stretches(state.t_s, slipping), (row + 0.35, 0.3), color=SLIPPING_RGB)
    ax.set_yticks([0.5, 1.5], ['rear (CS2)', 'front (CS1)'])
    ax.set_ylim(0, 2)
    ax.set_xlim(state.t_s[0], state.t_s[-1])
    ax.set_xlabel('time [s] since the first message')
    ax.set_title('Anchors')
    ax.legend([Patch(color=ENGAGED_RGB), Patch(color=RELEASED_RGB), Patch(color=SLIPPING_RGB)],
              ['pad engaged', 'released (casing)', 'slipping'], loc='upper right',
              bbox_to_anchor=(1, -0.25), ncol=3, fontsize=8, frameon=False)
    fig.tight_layout()
    return _png(fig)


def _numeric_fields(message) -> list[str]:
    return [name for name, value in vars(message).items()
            if isinstance(value, (int, float)) and not isinstance(value, bool)]


def shadow_comparison(run: Run) -> tuple[list[dict], str]:
    """Rows of measured against predicted, and how they were found; no rows when no shadow
    twin ran (the text says why). A row holds the ``quantity``, the ``rms`` and largest
    (``max_abs``) deviation, its ``series`` (t s, deviation) and, when both sides are known,
    ``compared`` (t s, measured, predicted)."""
    deviation = run.series.get(SHADOW_DEVIATION)
    if deviation is not None:
        rows = []
        for name in _numeric_fields(deviation.messages[0]):
            values = deviation.values(name)
            rows.append({'quantity': name, 'rms': float(np.sqrt(np.mean(values ** 2))),
                         'max_abs': float(np.max(np.abs(values))), 'series': (deviation.t_s,
                                                                             values)})
        return rows, f'/{SHADOW_DEVIATION}, as the shadow twin published it'
    backend = run.settings.get('backend')
    state, pump = run.series.get(topics.STATE), run.series.get(topics.PUMP_STATUS)
    if backend in (None, 'sim'):
        why = ('the backend was sim (the twin is the plant)' if backend else
               'the backend is unknown (no summary.json)')
        return [], f'No shadow twin ran: {why}, and the bag has no /{SHADOW_DEVIATION}.'
    if state is None or pump is None:
        return [], (f'A shadow twin ran beside the {backend} backend, but the bag lacks '
                    f'/{topics.STATE if state is None else topics.PUMP_STATUS}.')
    predicted = np.interp(pump.t_s, state.t_s, state.values('pressure'))
    values = pump.values('pressure') - predicted
    return [{'quantity': 'pressure_pa (measured - predicted)',
             'rms': float(np.sqrt(np.mean(values ** 2))), 'max_abs': float(np.max(np.abs(values))),
             'series': (pump.t_s, values),
             'compared': (pump.t_s, pump.values('pressure'), predicted)}], (
        f'The {backend} backend\'s pressure (/{topics.PUMP_STATUS}) against the shadow twin\'s '
        f'(/{topics.STATE}), the twin\'s taken at the measurement times.')


def shadow_plot(rows: list[dict]) -> bytes | None:
    if not rows:
        return None
    import matplotlib.pyplot as plt

    compared = [row for row in rows if 'compared' in row]
    count = len(rows) + len(compared)
    fig, axes = plt.subplots(count, 1, figsize=(11, 2.4 * count + 0.6), sharex=True,
                             squeeze=False)
    for ax, row in zip(axes[:len(compared), 0], compared):
        t_s, measured, predicted = row['compared']
        ax.plot(t_s, measured * 1e-3, color='C0', label='measured')
        ax.plot(t_s, predicted * 1e-3, color='C3', ls='--', label='predicted (shadow twin)')
        ax.set_ylabel('pressure [kPa gauge]', fontsize=8)
        ax.legend(loc='upper right', fontsize=8)
        ax.grid(True, alpha=0.3)
    for ax, row in zip(axes[len(compared):, 0], rows):
        ax.plot(*row['series'], color='C0')
        ax.axhline(0, color='k', lw=0.8)
        ax.set_ylabel(row['quantity'], fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title('Measured against predicted')
    axes[-1, 0].set_xlabel('time [s] since the first message')
    fig.tight_layout()
    return _png(fig)


# --- HTML --------------------------------------------------------------------------------

STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1120px; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
.banner { background: #fff3cd; border: 2px solid #e0a800; padding: 0.6em 1em; }
.banner ul { margin: 0.3em 0; }
table { border-collapse: collapse; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f0f0f0; } td.text { text-align: left; }
img.plot { width: 100%; max-width: 1100px; display: block; }
.bad { color: #b00; font-weight: bold; }
"""


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], text_columns=(0,)) -> str:
    head = ''.join(f'<th>{html.escape(h)}</th>' for h in header)
    body = ''.join('<tr>' + ''.join(
        f'<td class="text">{cell}</td>' if i in text_columns else f'<td>{cell}</td>'
        for i, cell in enumerate(row)) + '</tr>' for row in rows)
    return f'<table><tr>{head}</tr>{body}</table>'


def _figure(png: bytes | None, name: str, alt: str, absent: str, out_dir: Path) -> str:
    """The plot embedded (and written beside the report as ``name``), or why there is none."""
    if png is None:
        return f'<p>{html.escape(absent)}</p>'
    (out_dir / name).write_bytes(png)
    data = base64.b64encode(png).decode('ascii')
    return (f'<img class="plot" id="{name.removesuffix(".png")}" alt="{html.escape(alt)}" '
            f'src="data:image/png;base64,{data}">')


def _cycle_section(run: Run) -> str:
    rows, source = run.cycles()
    if not rows:
        return '<p>No cycle completed.</p>'
    cells = [[fmt.format(row.get(key, float('nan')) if key != 'cycle' else int(row[key]))
              for key, _, fmt in CYCLE_COLUMNS] for row in rows]
    totals = ['total'] + [f'{sum(r.get(k, 0.0) for r in rows):.3f}' if k in (
        'displacement_mm', 'duration_s', 'backslip_extension_mm', 'backslip_contraction_mm')
        else '' for k, _, _ in CYCLE_COLUMNS[1:]]
    return (f'<p>{len(rows)} cycle(s), from {html.escape(source)}.</p>'
            + _table([label for _, label, _ in CYCLE_COLUMNS], cells + [totals]))


def _settings_section(run: Run) -> str:
    summary = run.summary
    if summary is None:
        return '<p>No summary.json: the settings and exit codes are unknown.</p>'
    settings = dict(run.settings)
    for key in ('achieved_real_time_factor', 'wall_time_s', 'interrupted', 'reason', 'signals'):
        if key in summary:
            settings[key] = summary[key]
    result = summary.get('result') or {}
    settings.update({f'result.{k}': v for k, v in result.items()})
    rows = [[html.escape(str(k)), html.escape(f'{v:.3f}' if isinstance(v, float) else str(v))]
            for k, v in settings.items()]
    codes = summary.get('node_exit_codes') or {}
    killed = set(summary.get('nodes_killed') or [])
    code_rows = [[html.escape(name),
                  f'<span class="bad">{code}</span>' if code else str(code),
                  'killed' if name in killed else '']
                 for name, code in codes.items()]
    return ('<h2 id="settings">Settings</h2>' + _table(['setting', 'value'], rows, (0, 1))
            + '<h2 id="exit-codes">Node exit codes</h2>'
            + (_table(['node', 'exit code', ''], code_rows) if code_rows
               else '<p>summary.json lists no node exit codes.</p>'))


def _shadow_section(run: Run, out_dir: Path) -> str:
    rows, how = shadow_comparison(run)
    text = f'<p>{html.escape(how)}</p>'
    if not rows:
        return text
    table = _table(['quantity', 'RMS', 'largest |deviation|'],
                   [[html.escape(r['quantity']), f'{r["rms"]:.4g}', f'{r["max_abs"]:.4g}']
                    for r in rows])
    return text + table + _figure(shadow_plot(rows), 'report-shadow.png',
                                  'measured against predicted', '', out_dir)


def render(run: Run, out_dir: Path) -> str:
    """The report's HTML; its plots are also written to ``out_dir``."""
    name = (run.summary or {}).get('run') or run.path.name
    banner = ''
    if run.missing:
        items = ''.join(f'<li>{html.escape(m)}</li>' for m in run.missing)
        banner = (f'<div class="banner" id="banner"><strong>Incomplete run: this report lacks '
                  f'what the list names.</strong><ul>{items}</ul></div>')
    duration = max((s.t_s[-1] for s in run.series.values()), default=0.0)
    settings = run.settings
    lead = (f'{html.escape(str(settings.get("scene", "?")))} scene, tier '
            f'{html.escape(str(settings.get("tier", "?")))}, backend '
            f'{html.escape(str(settings.get("backend", "?")))}; {duration:.2f} s recorded, '
            f'{sum(len(s.messages) for s in run.series.values())} messages.')
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>Run report: {html.escape(name)}</title><style>{STYLE}</style></head>
<body>
<h1>Run report: {html.escape(name)}</h1>
{banner}
<p>{lead}</p>
<h2 id="crawl">Pressure, elongation and positions</h2>
{_figure(crawl_plot(run), 'report-crawl.png', 'pressure, elongation and positions against time',
         'No /worm/state messages: nothing to plot.', out_dir)}
<h2 id="anchors">Anchors</h2>
{_figure(anchor_plot(run), 'report-anchors.png', 'anchor states against time',
         'No /worm/state messages: no anchor states.', out_dir)}
<h2 id="cycles">Cycles</h2>
{_cycle_section(run)}
<h2 id="shadow">Measured against predicted</h2>
{_shadow_section(run, out_dir)}
{_settings_section(run)}
</body></html>
"""


def write_report(run_dir: Path | str) -> Path:
    """Write ``run_dir/report.html`` and its PNGs; return the report's path. RunError when
    ``run_dir`` is not a run folder with a bag."""
    import matplotlib
    matplotlib.use('Agg')
    run = load_run(run_dir)
    path = run.path / REPORT_NAME
    path.write_text(render(run, run.path), encoding='utf8')
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='worm_report', description=__doc__.split('\n\n')[0])
    parser.add_argument('run', type=Path, help='run folder of worm_bringup (runs/<run>)')
    args = parser.parse_args(argv)
    try:
        path = write_report(args.run)
    except RunError as error:
        print(f'worm_report: {error}', file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
