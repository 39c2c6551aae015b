"""A run folder like ``worm_bringup``'s, made without ROS: the L2 twin crawls under the gait
sequencer (``worm_sim``), and its state, the gait's status, the cycle reports and the pump's
status are written as a rosbag2 MCAP bag with ``worm_ros.bag``'s writer, at the sim times a
recorder on sim time would stamp them with.

``python -m tests.report.synthetic_run RUN_DIR --cycles N --kill-after-cycle K`` writes the bag
in a process that SIGKILLs itself during cycle K + 1, half-way through writing a chunk, as a
killed recorder leaves a bag (and no ``summary.json``, as bringup died too).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import sys
from pathlib import Path

from rosbags.interfaces import Nodetype
from rosbags.typesys import get_types_from_msg

from worm_ros.bag import STORAGE_PLUGINS, WORM_TOPICS, DurableWriter, worm_typestore
from worm_ros import topics
from worm_sim.gait import GaitConfig, GaitSequencer
from worm_sim.twin import Twin
from worm_sim.vocabulary import actuation

CONTROL_DT_S = 0.01
#: ROS time of the twin's t = 0 (the bag's times are not counted from zero).
CLOCK_ORIGIN_NS = 7 * 10**9
#: Messages written after the last cycle report before a kill.
WRITTEN_AFTER_LAST_CYCLE = 100
#: A deviation message of the shape a shadow twin might publish (a test-only type).
DEVIATION_TYPE = 'test_msgs/msg/ShadowDeviation'
DEVIATION_DEFINITION = 'std_msgs/Header header\nfloat64 pressure_pa\nfloat64 elongation_m\n'
DEVIATION_TOPIC = '/worm/shadow/deviation'


def _stamp(typestore, t_ns: int):
    time_type = typestore.types['builtin_interfaces/msg/Time']
    header_type = typestore.types['std_msgs/msg/Header']
    return header_type(stamp=time_type(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id='')


def message(typestore, typename: str, **given):
    """A ``typename`` message of ``given`` fields; the plain fields not given are zero, False or
    empty (the installed worm_msgs may have fields this code does not set)."""
    defaults = {'string': '', 'bool': False, 'float32': 0.0, 'float64': 0.0}
    for name, (kind, detail) in typestore.fielddefs[typename][1]:
        if name not in given:
            if kind != Nodetype.BASE:
                raise ValueError(f'{typename}.{name}: not a plain field; give it')
            given[name] = defaults.get(detail[0], 0)
    return typestore.types[typename](**given)


def crawl_messages(typestore, scene: str, cycles: int, backend: str = 'sim',
                   measured_gain: float = 1.0, deviation: bool = False):
    """Yield (topic, ROS time ns, message) of a twin crawling ``cycles`` cycles.

    ``measured_gain`` scales the pressure the pump status reports (a board that reads other than
    the twin predicts); ``deviation`` adds a message on ``DEVIATION_TOPIC`` per step.
    """
    twin = Twin(scene, 'L2')
    config = GaitConfig(**twin.scene.gait)
    sequencer = GaitSequencer(config, cycles)
    state = twin.state
    step = sequencer.start(state.time_s, state.front_position_m, state.rear_position_m)
    while True:
        t_ns = CLOCK_ORIGIN_NS + round(state.time_s * 1e9)
        header = _stamp(typestore, t_ns)
        duty, valve = actuation(step.action, config.inflate_duty)
        yield topics.STATE, t_ns, message(typestore, WORM_TOPICS[topics.STATE],
            header=header, body_length=state.body_length_m, elongation=state.elongation_m,
            pressure=state.pressure_pa, front_position=state.front_position_m,
            rear_position=state.rear_position_m, front_anchor=int(state.front_anchor),
            rear_anchor=int(state.rear_anchor), front_slipping=state.front_slipping,
            rear_slipping=state.rear_slipping, tier='L2', stable=state.stable,
            unstable_reason='', actuator_timeout=False, warnings=[])
        yield topics.GAIT, t_ns, message(typestore, WORM_TOPICS[topics.GAIT],
            header=header, phase=int(step.phase), cycle=step.cycle, cycles_goal=cycles,
            distance=step.distance_m, target_pressure=config.target_pressure_pa)
        yield topics.PUMP_STATUS, t_ns, message(typestore, WORM_TOPICS[topics.PUMP_STATUS],
            header=header, pressure=state.pressure_pa * measured_gain, pump_duty=duty,
            valve=int(valve), action=int(step.action), backend=backend, link_ok=True, fault=0,
            fault_text='', max_pressure=8000.0, active=True)
        if deviation:
            yield DEVIATION_TOPIC, t_ns, message(typestore, DEVIATION_TYPE,
                header=header, pressure_pa=state.pressure_pa * (measured_gain - 1.0),
                elongation_m=0.0)
        record = step.cycle_record
        if record is not None:
            yield topics.CYCLE, t_ns, message(typestore, WORM_TOPICS[topics.CYCLE],
                header=header, cycle=record.cycle, elongation=record.elongation_m,
                displacement=record.displacement_m,
                backslip_extension=record.backslip_extension_m,
                backslip_contraction=record.backslip_contraction_m,
                peak_pressure=record.peak_pressure_pa, duration=record.duration_s)
        if step.done:
            assert not step.fault, step.fault
            return
        state = twin.step(CONTROL_DT_S, duty, valve)
        step = sequencer.update(state.time_s, state.pressure_pa, state.elongation_m,
                                state.front_position_m, state.rear_position_m)


def write_run(run_dir: Path, cycles: int, scene: str = 'flat', backend: str = 'sim',
              measured_gain: float = 1.0, deviation: bool = False,
              kill_after_cycle: int | None = None, storage: str = 'mcap',
              namespace: str = '/') -> list[dict]:
    """Write ``run_dir/bag`` (and ``summary.json`` unless killed); return the cycle rows.
    The robot's topics are under ``namespace``, as ``worm_bringup --namespace`` puts them.

    With ``kill_after_cycle`` the process flushes the bag ``WRITTEN_AFTER_LAST_CYCLE``
    messages after that cycle's report, starts a chunk it never finishes, and SIGKILLs itself.
    """
    typestore = worm_typestore()
    typestore.register(get_types_from_msg(DEVIATION_DEFINITION, DEVIATION_TYPE))
    writer = DurableWriter(run_dir / 'bag', STORAGE_PLUGINS[storage])
    run_dir.mkdir(parents=True, exist_ok=True)
    writer.open()
    prefix = namespace.rstrip('/')
    names = {f'{prefix}/{topic}': msgtype for topic, msgtype in WORM_TOPICS.items()}
    if deviation:
        names[prefix + DEVIATION_TOPIC] = DEVIATION_TYPE
    connections = {name: writer.add_connection(name, msgtype, typestore=typestore)
                   for name, msgtype in names.items()}
    rows, left_before_kill = [], None
    for topic, t_ns, msg in crawl_messages(typestore, scene, cycles, backend, measured_gain,
                                           deviation):
        if left_before_kill == 0:
            writer.flush()
            # a chunk cut short by the kill: its opcode and length, a part of its bytes
            writer.storage.bio.write(struct.pack('<BQ', 0x06, 4096) + bytes(100))
            writer.storage.bio.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        name = prefix + (topic if topic.startswith('/') else f'/{topic}')
        writer.write(connections[name], t_ns, typestore.serialize_cdr(msg, names[name]))
        if topic == topics.CYCLE:
            rows.append({'cycle': msg.cycle, 'displacement_mm': msg.displacement * 1e3,
                         'elongation_mm': msg.elongation * 1e3,
                         'backslip_extension_mm': msg.backslip_extension * 1e3,
                         'backslip_contraction_mm': msg.backslip_contraction * 1e3,
                         'peak_pressure_kpa': msg.peak_pressure * 1e-3,
                         'duration_s': msg.duration})
            if msg.cycle == kill_after_cycle:
                left_before_kill = WRITTEN_AFTER_LAST_CYCLE
        elif left_before_kill:
            left_before_kill -= 1
    writer.close()
    summary = {
        'run': run_dir.name,
        'settings': {'cycles': cycles, 'pressure_kpa': 3.0, 'real_time_factor': 1.0,
                     'scene': scene, 'tier': 'L2', 'backend': backend, 'storage': storage,
                     'params_file': 'config/worm.yaml', 'namespace': namespace,
                     'discovery_range': 'LOCALHOST'},
        'achieved_real_time_factor': 1.0, 'interrupted': False, 'reason': 'completed',
        'signals': [], 'cycles': rows,
        'result': {'success': True, 'cycles_completed': len(rows),
                   'distance_mm': sum(r['displacement_mm'] for r in rows), 'message': ''},
        'wall_time_s': 3.0, 'bag': 'bag', 'bag_repair': None,
        'node_exit_codes': {'worm_sim_node': 0, 'worm_valve_controller': 0,
                            'worm_gait_manager': 0, 'worm_recorder': 0},
        'nodes_killed': [],
    }
    (run_dir / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('run_dir', type=Path)
    parser.add_argument('--cycles', type=int, required=True)
    parser.add_argument('--kill-after-cycle', type=int, default=None)
    args = parser.parse_args(argv)
    write_run(args.run_dir, args.cycles, kill_after_cycle=args.kill_after_cycle)
    return 0


if __name__ == '__main__':
    sys.exit(main())
