"""Bags made by the twin itself, in the layout ``worm_recorder`` writes (no ROS nodes).

The gait runs in closed loop on a twin of a (hidden) scene; every control period the bag gets
what the nodes publish: the valve controller's ``/worm/pump_status`` (the pressure it read)
and ``/worm/actuator`` (the command it then sent), the twin's ``/worm/state``, and the gait
manager's ``/worm/cycle``, each stamped with the sim time (as under a bringup) and recorded at
that time, serialized as CDR with the worm_msgs definitions of ``msg_defs``.
"""

from __future__ import annotations

from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer

from worm_sim import Twin
from worm_sim.cutoff import TargetCutoff
from worm_sim.gait import GaitSequencer
from worm_sim.recording import ACTUATOR, CYCLE, PUMP_STATUS, STATE, TOPIC_TYPES, worm_typestore
from worm_sim.runner import gait_config
from worm_sim.sensor import READING_LAG_S, lagged_step
from worm_sim.vocabulary import Action, actuation

#: the sim time at which the bag starts [s] (a bringup's clock is not at 0 when it records)
START_S = 1000.0


def _stamp(store, t_s: float):
    ns = round(t_s * 1e9)
    return store.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), ns


def twin_bag(path: Path, scene, cycles: int = 2, control_dt_s: float = 0.01, backend: str = "sim",
             topics=(ACTUATOR, PUMP_STATUS, STATE, CYCLE), namespace: str = "",
             tail_s: float = 0.5, hold_s: float = 0.0, gait: bool = True,
             plant_cutoff: bool = True) -> Path:
    """Write the bag of ``cycles`` gait cycles of ``scene`` (then ``tail_s`` of venting) to
    folder ``path``; only ``topics`` are recorded. ``hold_s`` > 0 starts with a leak-down test:
    inflate to the gait's target, hold the air that long, vent to the gait's vent pressure.
    ``gait`` False: only the venting tail (a bag with no INFLATE). ``plant_cutoff``: each INFLATE
    carries the target as the pump's own cut-off (a protocol 2 board, the twin node); else the
    controller stops the pump at the first reading at the target (a protocol 1 board). The
    ``serial`` backend's pressure is the board's reading: the twin's through the firmware
    filter's lag (:data:`worm_sim.sensor.READING_LAG_S`). Returns ``path``."""
    store = worm_typestore()
    T = store.types
    twin = Twin(scene, "L2")
    cfg = gait_config(scene)
    seq = GaitSequencer(cfg, cycles)
    s = twin.state
    step = seq.start(s.time_s, s.front_position_m, s.rear_position_m)
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {topic: writer.add_connection(f"{namespace}/{topic}", TOPIC_TYPES[topic], typestore=store)
             for topic in topics}

    def write(topic, msg, ns):
        if topic in conns:
            writer.write(conns[topic], ns, store.serialize_cdr(msg, TOPIC_TYPES[topic]))

    def header(t_s):
        stamp, ns = _stamp(store, START_S + t_s)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id="world"), ns

    lag_s = READING_LAG_S if backend == "serial" else 0.0
    reading = [twin.state.pressure_pa]
    latch = TargetCutoff() if backend == "serial" else twin.cutoff     # the board's, on its reading

    def tick(duty, valve, cutoff_pa=0.0):
        s = twin.state
        hdr, ns = header(s.time_s)
        write(PUMP_STATUS, T[TOPIC_TYPES[PUMP_STATUS]](
            header=hdr, pressure=reading[0], pump_duty=duty, valve=valve, action=0,
            backend=backend, link_ok=True, fault=0, fault_text="", max_pressure=15000.0,
            active=True, target_pressure=cutoff_pa, target_reached=latch.reached,
            plant_cuts_at_target=cutoff_pa > 0.0), ns)
        write(ACTUATOR, T[TOPIC_TYPES[ACTUATOR]](header=hdr, pump_duty=duty, valve=valve,
                                                 pump_cutoff_pressure=cutoff_pa), ns)
        write(STATE, T[TOPIC_TYPES[STATE]](
            header=hdr, body_length=s.body_length_m, elongation=s.elongation_m,
            pressure=s.pressure_pa, front_position=s.front_position_m,
            rear_position=s.rear_position_m, front_anchor=int(s.front_anchor),
            rear_anchor=int(s.rear_anchor), front_slipping=s.front_slipping,
            rear_slipping=s.rear_slipping, tier="L2", stable=s.stable, unstable_reason="",
            actuator_timeout=False, warnings=[], pump_cut_at_target=latch.reached,
            pump_cut_pressure=latch.reached_at_pa), ns)
        reading[0] = lagged_step(twin, control_dt_s, duty, valve, reading[0], lag_s, cutoff_pa,
                                 latch if backend == "serial" else None)
        return twin.state

    try:
        if hold_s > 0:
            target = cfg.target_pressure_pa
            while not (latch.reached or reading[0] >= target):
                tick(cfg.inflate_duty, 0, target if plant_cutoff else 0.0)
            for _ in range(round(hold_s / control_dt_s)):
                tick(0.0, 0)
            while twin.state.pressure_pa > cfg.vent_pressure_pa:
                tick(0.0, 1)
            s = twin.state
            step = seq.start(s.time_s, s.front_position_m, s.rear_position_m)
        while gait and not step.done:
            cutoff = cfg.target_pressure_pa if plant_cutoff and step.action == Action.INFLATE else 0.0
            s = tick(*actuation(step.action, cfg.inflate_duty), cutoff)
            step = seq.update(s.time_s, s.pressure_pa, s.elongation_m, s.front_position_m,
                              s.rear_position_m, latch.reached)
            rec = step.cycle_record
            if rec is not None:
                hdr, ns = header(s.time_s)
                write(CYCLE, T[TOPIC_TYPES[CYCLE]](
                    header=hdr, cycle=rec.cycle, elongation=rec.elongation_m,
                    displacement=rec.displacement_m, backslip_extension=rec.backslip_extension_m,
                    backslip_contraction=rec.backslip_contraction_m,
                    peak_pressure=rec.peak_pressure_pa, duration=rec.duration_s), ns)
        for _ in range(round(tail_s / control_dt_s)):
            tick(0.0, 1)
    finally:
        writer.close()
    return path
