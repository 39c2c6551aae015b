"""The digital twin: a scene's plant stepped by one tier, behind the API in docs/contracts.md."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from .cutoff import TargetCutoff, check_target
from .vocabulary import Valve
from .scene import Scene, build_plant, load_scene
from .tiers import tier_class
from .validity import Monitor


@dataclass(frozen=True)
class TwinState:
    """A snapshot of the twin, SI units; positions are world x along the crawl direction."""

    time_s: float
    body_length_m: float          # front_position_m - rear_position_m
    rest_length_m: float
    elongation_m: float           # body_length_m - rest_length_m
    pressure_pa: float            # gauge, in the chamber
    front_position_m: float       # front edge of the front extreme
    rear_position_m: float        # rear edge of the rear extreme
    front_anchor: bool            # CS1 pad engaged
    rear_anchor: bool             # CS2 pad engaged
    front_slipping: bool
    rear_slipping: bool
    stable: bool
    unstable_reason: str
    force_n: float                # axial force of the body on the extremes, pushing > 0
    front_pad_clearance_m: float  # >= 0
    rear_pad_clearance_m: float   # >= 0
    warnings: tuple[str, ...] = ()  # validity ranges left so far (worm_sim.validity), each naming
                                    # the effect, the quantity, its extreme and the range


class Twin:
    """``Twin(scene, tier="L2")``; ``scene`` is a :class:`Scene` or a scene name/path.

    ``max_step_s`` bounds the internal step (default: the tier's); :meth:`step` splits any
    ``dt_s`` into equal internal steps no longer than that. A fixed-step tier (L3, MuJoCo)
    steps exactly ``max_step_s`` and carries the remainder of ``dt_s`` to the next call.
    ``validity`` checks the scene against its effects' validity ranges at construction and
    the pressure and elongation after every :meth:`step`; ``state.warnings`` carries the result.
    ``cutoff`` is the pump's own cut-off at an INFLATE target (:meth:`step`'s
    ``pump_cutoff_pa``), as a pump-driver board has one.
    """

    def __init__(self, scene: Scene | str, tier: str = "L2", max_step_s: float | None = None) -> None:
        if isinstance(scene, str):
            scene = load_scene(scene)
        if not isinstance(scene, Scene):
            raise ValueError(f"scene: expected a Scene or a scene name, got {type(scene).__name__}")
        cls = tier_class(tier)
        if max_step_s is not None and not (isinstance(max_step_s, numbers.Real)
                                           and math.isfinite(max_step_s) and max_step_s > 0):
            raise ValueError(f"max_step_s: must be a positive number of seconds, got {max_step_s!r}")
        self.scene = scene
        self.tier_name = tier
        self.plant = build_plant(scene)
        self.tier = cls(self.plant)
        self.validity = Monitor(self.plant)
        if max_step_s is not None:
            self.tier.use_step(float(max_step_s))
        self.max_step_s = self.tier.default_step_s
        self._debt = 0.0          # time owed to a fixed-step tier [s]
        self.cutoff = TargetCutoff()

    def step(self, dt_s: float, pump_duty: float, valve: int,
             pump_cutoff_pa: float = 0.0) -> TwinState:
        """Advance ``dt_s`` seconds under ``pump_duty`` in [0, 1] and ``valve`` (0 closed, 1 vent).

        ``pump_cutoff_pa`` > 0 (Pa gauge): the pump stops before the first internal step that
        starts at or above it, and stays stopped while the same cut-off is renewed
        (``worm_sim.cutoff``): the target where the sample is, at the tier's own step.
        """
        if not (isinstance(dt_s, numbers.Real) and math.isfinite(dt_s) and dt_s >= 0):
            raise ValueError(f"dt_s: must be a finite number of seconds >= 0, got {dt_s!r}")
        if not (isinstance(pump_duty, numbers.Real) and 0.0 <= pump_duty <= 1.0):
            raise ValueError(f"pump_duty: must be in [0, 1], got {pump_duty!r}")
        if valve not in (Valve.CLOSED, Valve.VENT):
            raise ValueError(f"valve: must be {int(Valve.CLOSED)} (closed) or {int(Valve.VENT)} (vent), got {valve!r}")
        tier = self.tier
        if dt_s == 0 or not tier.stable:
            return self.state
        if tier.fixed_step:
            h = self.max_step_s
            self._debt += dt_s
            n = int(self._debt / h + 1e-9)
            self._debt -= n * h
        else:
            n = max(1, math.ceil(dt_s / self.max_step_s - 1e-9))
            h = dt_s / n
        duty, valve = float(pump_duty), int(valve)
        dt_s = float(dt_s)
        cutoff = self.cutoff
        cutoff.command(check_target(pump_cutoff_pa) if duty > 0.0 else 0.0)
        watch = cutoff.target_pa > 0.0
        for _ in range(n):
            if watch and cutoff.observe(tier.p):
                duty = 0.0
            tier.advance(h, duty, valve)
            if not tier.stable:
                break
        self.validity.observe(tier.p, tier.xf - tier.xr - self.plant.rest_length)
        return self.state

    @property
    def state(self) -> TwinState:
        t = self.tier
        length = t.xf - t.xr
        front_clear, rear_clear = t.pad_clearances()
        return TwinState(t.t, length, self.plant.rest_length, length - self.plant.rest_length, t.p,
                         t.xf, t.xr, t.front_anchor, t.rear_anchor, t.front_slipping,
                         t.rear_slipping, t.stable, t.unstable_reason, t.force, front_clear, rear_clear,
                         self.validity.warnings)
