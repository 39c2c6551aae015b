"""The words the whole system shares, defined once: what the gait asks for (``Action``), the
valve's two states (``Valve``), what an action means for the pump and the valve, and the
pressure at which an over-pressure trip re-arms.

The values are the wire values everywhere: ``worm_msgs/ValveCommand`` actions,
``worm_msgs/ActuatorCommand`` ``VALVE_*`` and the board's valve codes (docs/protocol.md); tests
check the ROS messages and the firmware's header against them. No ROS here.
"""
from __future__ import annotations

import enum


class Action(enum.IntEnum):
    """A valve command: what the gait asks of the pump and the valve."""

    HOLD = 0     # pump off, valve closed: keep the air
    INFLATE = 1  # pump on, valve closed
    DEFLATE = 2  # pump off, valve open to the atmosphere: the safe state


class Valve(enum.IntEnum):
    """The vent valve: closed holds the air in the chamber, vent lets it out."""

    CLOSED = 0
    VENT = 1


#: After an over-pressure trip the pump may run again only once the pressure is below this
#: fraction of the limit: the host's policy (``worm_ros.safety``) and the board's CLEAR
#: (``CLEAR_REARM_PERMILLE`` in firmware/src/control.h; a test compares).
REARM_FRACTION = 0.9


def actuation(action: Action, inflate_duty: float) -> tuple[float, Valve]:
    """(pump duty in [0, 1], valve) that ``action`` commands; INFLATE runs at ``inflate_duty``."""
    if action == Action.INFLATE:
        return inflate_duty, Valve.CLOSED
    if action == Action.HOLD:
        return 0.0, Valve.CLOSED
    return 0.0, Valve.VENT
