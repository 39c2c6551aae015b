"""The seam between the valve-controller node and whatever drives the pump.

A backend owns the link to the plant (the twin, or the pump-driver board). The node owns the
safety policy (pressure limit, command watchdog, e-stop latch) and calls the backend only
through this interface, from its own executor thread. Units are SI: pressure in Pa gauge, duty
in [0, 1], valve as ``worm_msgs/ActuatorCommand`` constants (0 = closed, 1 = vent).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

from rclpy.node import Node


@dataclass(frozen=True)
class BackendReading:
    """The latest state the backend knows of the plant.

    ``fault`` carries ``worm_msgs/PumpStatus`` FAULT_* bits raised by the backend itself (for
    example a fault the board latched, or FAULT_LINK); the node ORs in its own.
    ``stamp_s`` is the monotonic time (s) the reading arrived, None before the first one.
    ``target_reached``: the plant reports that it cut its pump at the INFLATE target.
    ``sample_time_ns``: the plant's own clock at the sample (the twin's sim time), where it has
    one; a lockstep answer carries it.
    ``sample_s``: the monotonic time (s) the plant took the sample, where the backend knows it
    (a board's uptime mapped onto the host's clock); ``/worm/pump_status`` is stamped with it.
    """

    pressure_pa: float
    pump_duty: float
    valve: int
    link_ok: bool
    fault: int = 0
    fault_text: str = ''
    stamp_s: float | None = None
    target_reached: bool = False
    sample_time_ns: int | None = None
    sample_s: float | None = None


@dataclass(frozen=True)
class ResetOutcome:
    """What a reset cleared on the plant, and what it could not clear, each with why."""

    cleared: tuple[str, ...] = ()
    not_cleared: tuple[str, ...] = ()


@dataclass(frozen=True)
class BackendDiagnostics:
    """Key/value link statistics for ``/diagnostics``; ``level`` is a DiagnosticStatus level."""

    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


class PumpBackend(ABC):
    """What the valve controller needs of a pump driver."""

    #: Name reported in ``PumpStatus.backend``.
    name: str = ''

    #: Set by the node: called (from any thread) when a fresh reading arrives, so the node
    #: runs its safety checks at once instead of at its next control period. It must return
    #: at once (the node triggers a guard condition): a backend's I/O thread calls it.
    on_reading: Callable[[], None] | None = None

    #: Whether readings arrive on the node's executor thread (a subscription's callback):
    #: then ``on_reading`` is the node's control step itself, with no guard condition and no
    #: wake of the executor in between.
    readings_on_executor: bool = False

    def notify_reading(self) -> None:
        """Tell the node a fresh reading arrived (backends call this; optional)."""
        if self.on_reading is not None:
            self.on_reading()

    @classmethod
    def declare_parameters(cls, node: Node) -> None:
        """Declare this backend's own ROS parameters on ``node`` (with descriptors and ranges)
        and refuse (ParameterError) a combination of them that cannot work."""

    @classmethod
    @abstractmethod
    def from_node(cls, node: Node) -> PumpBackend:
        """Build the backend from ``node``'s parameters; may create subscriptions on ``node``."""

    def connect(self, timeout_s: float) -> str | None:
        """Wait up to ``timeout_s`` for the link to the plant (the node's configure); return
        None when it is up, else why not. The default has no link to wait for."""
        return None

    def activate(self) -> None:
        """Enable the plant's outputs (the node's activate); the default has none to enable."""

    def deactivate(self) -> None:
        """Disable the plant's outputs, safe state (the node's deactivate); default: nothing
        beyond the vent the node commands."""

    @abstractmethod
    def apply(self, pump_duty: float, valve: int, target_pressure_pa: float = 0.0) -> None:
        """Command the pump duty (0..1) and valve; must not block for long.
        ``target_pressure_pa`` > 0: the action in force is INFLATE, and a plant that can cuts
        the pump itself once its own reading reaches it (0: no target)."""

    @property
    def plant_cuts_at_target(self) -> bool:
        """Whether the plant itself cuts the pump at ``apply``'s target; the default cannot."""
        return False

    @abstractmethod
    def reading(self) -> BackendReading:
        """Return the latest known plant state without blocking."""

    @abstractmethod
    def estop(self) -> None:
        """Forward an emergency stop: pump off and vent, latched on the plant where it can be."""

    @abstractmethod
    def reset(self) -> ResetOutcome:
        """Clear an emergency stop or latched fault on the plant, where there is one; may wait
        briefly for the plant to confirm."""

    @abstractmethod
    def safe_stop(self) -> None:
        """Bring the plant to its safe state (pump off, vent) as fast as possible."""

    def answered(self) -> None:
        """The node has answered the latest reading (lockstep): the plant may now send the
        next one. The default plant does not wait for answers."""

    def diagnostics(self) -> BackendDiagnostics | None:
        """Return link statistics for ``/diagnostics``, or None if the backend has none."""
        return None

    def close(self) -> None:
        """Release resources after ``safe_stop``; the default has nothing to release."""
