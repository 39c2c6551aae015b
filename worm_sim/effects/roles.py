"""What a tier may ask the plant for: one protocol per role, and a stand-in for an unfilled role.

An effect fills a role by naming it in its class attribute ``ROLE`` and implementing the
role's protocol; :func:`worm_sim.plant.build_plant` checks both and wires it in. The tiers talk
to the roles only, never to an effect by name, so a new effect is one module plus its line in
``effects.REGISTRY``:

* ``actuator`` (:class:`Actuator`, required): the axial force of the body on the two extremes;
* ``chamber`` (:class:`Chamber`): the air in the actuator, its pressure under pump and valve;
* ``anchoring`` (:class:`Anchoring`): which pad touches the ground in each phase;
* ``ground`` (:class:`Ground`): the friction limits of each extreme;
* ``contact_model`` (:class:`ContactModel`): a 3D contact model (tier L3 only);
* ``loads`` (:class:`BodyLoad`, any number): masses and gravity on the extremes (:class:`Loads`).

A role no listed effect fills gets its stand-in (:class:`InstantSupply`, :class:`PhaseAnchoring`,
:class:`IdealGround`); ``contact_model`` has none. SI units throughout; the phase's
``direction`` is +1 while the actuation force pushes (pumping), -1 while it pulls (venting),
0 at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from .pneumatics import STANDARD_ATMOSPHERE_PA
from ..vocabulary import Valve

#: an "infinite" friction capacity [N] for ideal anchors; finite so arithmetic stays finite
IDEAL_HOLD_N = 1e9
#: pad height [m] reported for a lifted end when no effect models the pads (nominal)
NOMINAL_LIFT_M = 1e-3
#: rear pad height above the ground at rest [m] when no effect models the pads
DEFAULT_GAP_M = 0.002


@runtime_checkable
class Actuator(Protocol):
    """Axial force ``F = k (e_free(p) - e) - c de/dt`` of the body on the extremes."""

    stiffness: float       # k [N/m]
    damping: float         # c [N*s/m]
    area: float            # pressure area [m^2]

    def free_elongation(self, p: float) -> float: ...          # [m] at gauge p [Pa]
    def free_elongation_slope(self, p: float) -> float: ...    # [m/Pa]


@runtime_checkable
class Chamber(Protocol):
    """Gauge pressure of the actuator's air under pump ``duty`` in [0, 1] and ``valve``.

    ``resolves_flows`` is True for a chamber whose pressure is an ODE of its air flows (it is
    then also a :class:`FlowChamber`, and the tiers couple its air spring to the motion), False
    for a prescribed supply.
    """

    resolves_flows: bool
    atmosphere_pa: float        # ambient absolute pressure [Pa]
    pressure_limit_pa: float    # the highest gauge pressure it can reach [Pa]

    def volume(self, elongation: float) -> tuple[float, float]: ...   # (V [m^3], dV/de [m^2])

    def step(self, p: float, h: float, duty: float, valve: int, volume: float,
             dvolume_dp: float = 0.0, volume_rate: float = 0.0) -> float: ...

    # (pressure [Pa] after the step at the start's volume, -dp/de [Pa/m] of the sealed air)
    def predict(self, p: float, h: float, duty: float, valve: int, volume: float,
                dvolume_de: float, elongation_rate: float) -> tuple[float, float]: ...


@runtime_checkable
class FlowChamber(Chamber, Protocol):
    """A chamber whose pressure is an ODE of its air flows (L2's accuracy guard reads these)."""

    def flows(self, p: float, duty: float, valve: int): ...            # AirFlows [m^3/s]
    def rate(self, p: float, duty: float, valve: int, volume: float,
             volume_rate: float) -> float: ...                          # dp/dt [Pa/s]
    def time_constant(self, p: float, duty: float, valve: int, volume: float,
                      p_floor: float) -> float: ...                     # [s]
    def step_doubled(self, p: float, h: float, duty: float, valve: int, volume: float,
                     volume_rate: float) -> tuple[float, float]: ...   # (one step, two halves) [Pa]


@runtime_checkable
class Anchoring(Protocol):
    """Which pad touches the ground, from the direction of the actuation force."""

    gap_m: float     # rear pad height above the ground at rest [m]

    def engaged(self, direction: int) -> tuple[bool, bool]: ...          # (front, rear) pad
    def clearances(self, direction: int) -> tuple[float, float]: ...     # (front, rear) [m] >= 0
    def pad_targets(self, direction: int) -> tuple[float, float]: ...    # (front lift, rear output) [m]


@runtime_checkable
class Ground(Protocol):
    """Friction between each extreme and the ground."""

    ideal: bool      # an engaged pad never slips, a casing offers no resistance

    def limits(self, pad_engaged: bool, normal_n: float) -> tuple[float, float]: ...  # (static, kinetic) [N]


@runtime_checkable
class ContactModel(Protocol):
    """A 3D contact model of the plant (tier L3)."""

    def build(self, plant): ...      # the simulator's model of ``plant``


@dataclass
class Loads:
    """Masses [kg] of the extremes and the ground's slope [rad, uphill > 0] the loads act on."""

    mass_front_kg: float
    mass_rear_kg: float
    slope_rad: float = 0.0


@runtime_checkable
class BodyLoad(Protocol):
    """An effect that adds to the masses on the extremes or tilts the gravity they feel."""

    def apply_loads(self, loads: Loads) -> None: ...


def missing_members(effect, protocol) -> list[str]:
    """The members of ``protocol`` (its attributes and methods, with its bases') that
    ``effect`` lacks, sorted; empty when it implements the protocol.

    The same test as ``isinstance(effect, protocol)`` on these runtime-checkable protocols,
    but through plain attribute look-ups: since Python 3.12 ``isinstance`` reads the
    instance's ``__dict__`` (``inspect.getattr_static``), which makes CPython give up the
    instance's compact attribute storage, and every later attribute read of the effect in a
    tier's step becomes about a quarter slower.
    """
    members = set()
    for base in protocol.__mro__:
        if getattr(base, "_is_protocol", False) and base is not Protocol:
            members.update(name for name in vars(base) if not name.startswith("_"))
            members.update(getattr(base, "__annotations__", {}))
    return sorted(name for name in members if not hasattr(effect, name))


ROLES = {"actuator": Actuator, "chamber": Chamber, "anchoring": Anchoring, "ground": Ground,
         "contact_model": ContactModel, "loads": BodyLoad}
#: roles that several effects may fill at once (the others take one effect each)
SHARED_ROLES = ("loads",)


class InstantSupply:
    """Chamber stand-in: the gait's target pressure at once while pumping, 0 while venting,
    unchanged while holding; no air volume and no flows."""

    resolves_flows = False
    atmosphere_pa = STANDARD_ATMOSPHERE_PA

    def __init__(self, target_pa: float) -> None:
        self.pressure_limit_pa = target_pa

    def volume(self, elongation: float) -> tuple[float, float]:
        """No air is modelled: (0, 0)."""
        return 0.0, 0.0

    def step(self, p: float, h: float, duty: float, valve: int, volume: float,
             dvolume_dp: float = 0.0, volume_rate: float = 0.0) -> float:
        """Pressure [Pa] after the step (the chamber's arguments are ignored)."""
        if valve == Valve.VENT:
            return 0.0
        return self.pressure_limit_pa if duty > 0.0 else p

    def predict(self, p: float, h: float, duty: float, valve: int, volume: float,
                dvolume_de: float, elongation_rate: float) -> tuple[float, float]:
        """(The supply's pressure [Pa], no air spring: 0)."""
        return self.step(p, h, duty, valve, 0.0), 0.0


class PhaseAnchoring:
    """Anchoring stand-in: pushing engages the rear pad, pulling or rest the front one; a
    lifted pad is :data:`NOMINAL_LIFT_M` above the ground; the pads do not move (L3)."""

    gap_m = DEFAULT_GAP_M

    def engaged(self, direction: int) -> tuple[bool, bool]:
        return direction <= 0, direction > 0

    def clearances(self, direction: int) -> tuple[float, float]:
        front, rear = self.engaged(direction)
        return (0.0 if front else NOMINAL_LIFT_M), (0.0 if rear else NOMINAL_LIFT_M)

    def pad_targets(self, direction: int) -> tuple[float, float]:
        return 0.0, 0.0


class IdealGround:
    """Ground stand-in (and L0's ground): an engaged pad holds any force, a casing none."""

    ideal = True

    def limits(self, pad_engaged: bool, normal_n: float) -> tuple[float, float]:
        return (IDEAL_HOLD_N, IDEAL_HOLD_N) if pad_engaged else (0.0, 0.0)
