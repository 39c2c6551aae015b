"""The worm's ROS names, once.

Topics, services and the action are relative names, resolved in the node's namespace: at the
root they are ``/worm/state`` and so on, and ``worm_bringup --namespace r1`` moves a whole robot
to ``/r1/worm/...``, so that two robots share one graph. ``tf`` too is relative: ``/tf`` at the
root, ``/r1/tf`` in a namespace (the multi-robot convention of Nav2; point RViz's TF at it with
``--ros-args -r /tf:=/r1/tf``). ``/clock`` and ``/diagnostics`` stay
global, as ROS tools expect them; a namespaced bringup remaps ``/clock`` to ``/<ns>/clock``, so
each robot runs on the sim time of its own twin.
"""
STATE = 'worm/state'
VALVE_COMMAND = 'worm/valve_command'
ACTUATOR = 'worm/actuator'
PUMP_STATUS = 'worm/pump_status'
GAIT = 'worm/gait'
CYCLE = 'worm/cycle'
MARKERS = 'worm/markers'
TF = 'tf'
SHADOW_DEVIATION = 'worm/shadow/deviation'
CRAWL = 'worm/crawl'
ESTOP = 'worm/estop'
RESET = 'worm/reset'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'

#: The node a valve controller obeys by default: the gait manager in its own namespace.
GAIT_MANAGER_NODE = 'worm_gait_manager'


def clock_topic(namespace: str) -> str:
    """The sim-time clock of a robot in ``namespace`` (``/clock`` at the root)."""
    namespace = namespace.strip('/')
    return f'/{namespace}/clock' if namespace else CLOCK
