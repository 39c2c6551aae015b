"""The pump cut-off at the INFLATE target: one rule for every place that reads the pressure
next to the pump (the valve controller at its readings, the twin at its samples, the board at
its ADC rate, ``firmware/src/control.c``).

An INFLATE may carry a target pressure. Once a reading reaches it the pump stops (the action
in force becomes HOLD: pump off, valve closed) and stays stopped, even if the pressure then
falls as the bellows stretch, until a command without that target: the next HOLD or DEFLATE
re-arms it. Pressures in Pa gauge; a target of 0 means none.
"""
from __future__ import annotations

import math


def check_target(target_pa: float) -> float:
    """``target_pa`` as a float; ValueError naming it unless it is finite and >= 0 Pa."""
    value = float(target_pa)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f'target_pressure: must be a finite pressure >= 0 Pa (0: none), got '
                         f'{target_pa!r}')
    return value


class TargetCutoff:
    """The latch: armed by each command, tripped by a reading at or above the target."""

    def __init__(self) -> None:
        self.target_pa = 0.0
        self.reached = False

    def command(self, target_pa: float) -> None:
        """A command arrived: ``target_pa`` > 0 for an INFLATE with a target, else 0. Renewing
        the same target keeps the latch; any other command re-arms it."""
        if target_pa != self.target_pa or target_pa <= 0.0:
            self.reached = False
        self.target_pa = target_pa if target_pa > 0.0 else 0.0

    def trip(self) -> None:
        """The plant reports that it cut its pump at this target: latch as if read here."""
        if self.target_pa > 0.0:
            self.reached = True

    def observe(self, pressure_pa: float) -> bool:
        """Take a reading; True while the pump must stay off for the target."""
        if self.target_pa > 0.0 and pressure_pa >= self.target_pa:
            self.reached = True
        return self.reached
