"""Parameter declaration with descriptors, ranges and errors that name the parameter.

Every node declares its parameters through these helpers so that a value outside its range, of
the wrong type or not among its choices stops the node with ``ParameterError`` saying which
parameter and why. Units are SI and are part of each description. The nodes read their
parameters once, at start-up, so every parameter is declared read-only: a later
``set_parameters`` is refused rather than silently ignored.
"""
from __future__ import annotations

from collections.abc import Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter


class ParameterError(ValueError):
    """A parameter value was refused; the message starts with the parameter's name."""


def _declare(node: Node, name: str, default, descriptor: ParameterDescriptor):
    try:
        return node.declare_parameter(name, default, descriptor).value
    except ParameterException as error:
        raise ParameterError(f'{name}: {error}') from None
    except TypeError as error:
        raise ParameterError(f'{name}: wrong type ({error})') from None


def _renamed(node: Node, name: str, old_name: str | None, default):
    """The default of ``name``: the value given under its deprecated ``old_name``, if any
    (with a warning), else ``default``. Both names given with different values is an error."""
    if old_name is None:
        return default
    old = node.declare_parameter(old_name, None, ParameterDescriptor(
        description=f'deprecated: renamed {name}', read_only=True, dynamic_typing=True)).value
    if old is None:
        return default
    node.get_logger().warning(f'parameter {old_name} is deprecated (it goes in the next '
                              f'release): it is now {name}')
    return old


def _check_not_both(node: Node, name: str, old_name: str | None, value) -> None:
    old = node.get_parameter(old_name).value if old_name else None
    if old is not None and old != value:
        raise ParameterError(f'{name}: {value!r} given, and {old!r} under its old name '
                             f'{old_name}: give only {name}')


def declare_float(node: Node, name: str, default: float, description: str,
                  low: float, high: float, *, old_name: str | None = None) -> float:
    """Declare a float parameter constrained to [low, high]; return its value. ``old_name``
    is a deprecated name still read, with a warning."""
    descriptor = ParameterDescriptor(
        description=description, read_only=True,
        floating_point_range=[FloatingPointRange(from_value=float(low), to_value=float(high))])
    given = _renamed(node, name, old_name, default)
    if not isinstance(given, (int, float)) or isinstance(given, bool):
        raise ParameterError(f'{old_name}: {given!r} is not a number')
    # rclpy accepts an integer override for a float parameter; normalise it.
    value = float(_declare(node, name, float(given), descriptor))
    _check_not_both(node, name, old_name, value)
    return value


def declare_int(node: Node, name: str, default: int, description: str,
                low: int, high: int, *, old_name: str | None = None) -> int:
    """Declare an integer parameter constrained to [low, high]; return its value. ``old_name``
    is a deprecated name still read, with a warning."""
    descriptor = ParameterDescriptor(
        description=description, read_only=True,
        integer_range=[IntegerRange(from_value=int(low), to_value=int(high), step=1)])
    given = _renamed(node, name, old_name, default)
    if not isinstance(given, int) or isinstance(given, bool):
        raise ParameterError(f'{old_name}: {given!r} is not an integer')
    value = int(_declare(node, name, given, descriptor))
    _check_not_both(node, name, old_name, value)
    return value


def declare_bool(node: Node, name: str, default: bool, description: str) -> bool:
    """Declare a boolean parameter; return its value."""
    descriptor = ParameterDescriptor(description=description, read_only=True)
    return bool(_declare(node, name, bool(default), descriptor))


def declare_choice(node: Node, name: str, default: str, description: str,
                   choices: Sequence[str]) -> str:
    """Declare a read-only string parameter that must be one of ``choices``; return it."""
    descriptor = ParameterDescriptor(
        description=f'{description} (one of: {", ".join(choices)})', read_only=True,
        additional_constraints=f'one of: {", ".join(choices)}')
    value = _declare(node, name, default, descriptor)
    if value not in choices:
        raise ParameterError(f'{name}: {value!r} is not one of {", ".join(choices)}')
    return value


def declare_string(node: Node, name: str, default: str, description: str) -> str:
    """Declare a read-only string parameter; return it."""
    descriptor = ParameterDescriptor(description=description, read_only=True)
    return str(_declare(node, name, default, descriptor))


def declare_string_list(node: Node, name: str, default: Sequence[str],
                        description: str) -> list[str]:
    """Declare a read-only string-array parameter; return it as a list."""
    descriptor = ParameterDescriptor(description=description, read_only=True)
    try:
        value = node.declare_parameter(
            name, Parameter.Type.STRING_ARRAY if not default else list(default), descriptor).value
    except ParameterException as error:
        raise ParameterError(f'{name}: {error}') from None
    return list(value or [])
