"""The ROS-free mirrors of the worm_msgs constants agree with the messages: a value changed on
one side only fails here."""
from worm_msgs.msg import ActuatorCommand, PumpStatus, ValveCommand

from worm_sim.vocabulary import Action, Valve
from worm_ros import safety


def test_fault_bits_are_the_pump_status_constants():
    assert {f.name: int(f) for f in safety.Fault} == {
        name[len('FAULT_'):]: getattr(PumpStatus, name) for name in dir(PumpStatus)
        if name.startswith('FAULT_') and name != 'FAULT_NONE'}


def test_actions_are_the_valve_command_constants():
    assert {a.name: int(a) for a in Action} == {
        name: getattr(ValveCommand, name) for name in ('HOLD', 'INFLATE', 'DEFLATE')}


def test_valve_states_are_the_actuator_command_constants():
    assert {f'VALVE_{v.name}': int(v) for v in Valve} == {
        name: getattr(ActuatorCommand, name) for name in dir(ActuatorCommand)
        if name.startswith('VALVE_')}
