"""Names for bit-flag values, shared by the board's fault flags and PumpStatus's FAULT_* bits."""
from __future__ import annotations

import enum


def flag_names(bits: int, flags: type[enum.IntEnum] | type[enum.IntFlag]) -> str:
    """``ESTOP|LINK`` for the members of ``flags`` set in ``bits``; a set bit that no member
    names is given by its value (``0x40``); ``none`` when no bit is set."""
    members = [member for member in flags if member and int(bits) & member == member]
    names = [member.name for member in members]
    unknown = int(bits) & ~sum(int(member) for member in flags)
    if unknown:
        names.append(f'0x{unknown:02x}')
    return '|'.join(names) or 'none'
