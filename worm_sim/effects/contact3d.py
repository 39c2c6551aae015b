"""3D contact: the casings and pads as MuJoCo boxes on a ground plane (used by tier L3).

Importing this module is light; building the effect imports MuJoCo, so only a scene that
lists ``contact3d`` pays for it. Geometry (paper): casings 58.87 x 41 x 46 mm, pads 8 mm
long and 12 mm wide (the CS thickness), CS1's 5 mm and CS2's 3 mm tall, under the middle of
each casing. Each extreme slides along x and z (no pitch, no roll: the robot crawls
straight); the bellows are a fixed tendon (front x - rear x = elongation) with the stack's
stiffness and damping.

**Slope.** The model's frame is the ground's: x up the slope, z its normal. Gravity is
tilted into it, ``g (-sin a, 0, -cos a)`` with ``a`` the ``incline`` effect's angle, so the
normal load is ``m g cos a`` and the weight pulls each end down the slope by ``m g sin a``.

**Cellular structure as a compliant actuator.** Each pad hangs from its casing on a slide
joint along z, driven by a MuJoCo position actuator: the CS output the cellular effect
gives for the current axial force is the actuator's target, the CS's vertical stiffness is
its gain ``kp``, and the CS lag (``cs_time_constant_s``) is the actuator's first-order
filter. The pad therefore presses on the ground with whatever the spring carries, and the
contact force is the share of the extreme's weight that the spring lifts off the casing (all
of it when the target is below the ground by more than ``m g / kp``), never a force made by
driving a geom into the ground. Numbers (``worm_sim.fea`` frame of the 2x2 structures,
40 x 40 mm, 1.5 mm TPU struts at E = 12 MPa, 12 mm deep, input edge held, top fixed, a
vertical load on the rigid bottom edge): CS2 (149 deg) 20.2 kN/m, CS1 (220 deg) 16.4 kN/m,
so the default weight (0.05 kg) compresses a pad by about 0.03 mm, far less than the 3.2 mm
by which CS2 overshoots its 2 mm gap. Damping: ``cs_damping_ratio`` (0.1, TPU's loss factor
about 0.2; assumption) times the critical ``2 sqrt(kp m)`` of the extreme ``m`` on its pad.

MuJoCo integrates the actuator's spring explicitly, and a 2 g pad on 20 kN/m rings at
3.2 krad/s, beyond what a 1 ms step resolves. The pad joint therefore gets an armature
(inertia of the pad's motion relative to its casing only: no weight, no momentum of the
robot) that brings that mode to ``omega h = 1``: ``kp h^2 - m_pad``, 18 g at 1 ms, zero
below 0.3 ms. It slows the pad's own response to about 6 h, far below the 20 ms CS lag;
:meth:`Contact3D.pad_armature` recomputes it when the tier's step changes. (Heavy joint
damping instead would not do: MuJoCo sizes contact forces before its implicit damping
update, so a pad damped that hard is pushed through the ground.)

**Ground contact.** Soft contacts with a time constant ``contact_time_constant_s`` and an
impedance near 1 (:data:`CONTACT_SOLIMP`), so the ground is close to rigid whatever the
load and the mass behind the contact.

**Friction.** MuJoCo has one coefficient per contact; the tier sets it every step to the
static coefficient of an end at rest and the kinetic one of an end that slides (as L2
does). MuJoCo's soft friction cone lets a stuck contact creep in proportion to its load;
the ``noslip`` post-solver (``noslip_iterations``) removes that creep, so an end whose
friction exceeds the force on it does not move.
"""

from __future__ import annotations

import math

from ..params import Param, ParamGroup

PARAMS = ParamGroup("contact3d", (
    Param("timestep_s", "s", 1e-3, "MuJoCo time step", lo=1e-5, hi=0.01),
    Param("contact_time_constant_s", "s", 4e-3,
          "contact stiffness as MuJoCo solref time constant (>= 2 steps)", lo=1e-4, hi=0.1),
    Param("integrator", "-", "implicitfast", "MuJoCo integrator", kind=str,
          choices=("Euler", "implicit", "implicitfast", "RK4")),
    Param("cs_time_constant_s", "s", 0.02,
          "the pads follow the CS output through this lag (a CS does not jump; assumption)",
          lo=0.0),
    Param("cs2_stiffness_n_per_m", "N/m", 20.2e3,
          "vertical stiffness of CS2 under its pad (FE frame of the 2x2 structure, 1.5 mm struts)",
          lo=0.0, lo_open=True),
    Param("cs1_stiffness_n_per_m", "N/m", 16.4e3,
          "vertical stiffness of CS1 under its pad (FE frame of the 2x2 structure, 1.5 mm struts)",
          lo=0.0, lo_open=True),
    Param("cs_damping_ratio", "1", 0.1,
          "CS damping over the critical 2 sqrt(k m) of the extreme on its pad (assumption)",
          lo=0.0, lo_open=True),
    Param("noslip_iterations", "1", 10,
          "MuJoCo noslip iterations: remove the soft friction cone's creep (0 = creep)",
          kind=int, lo=0, hi=1000),
    Param("pad_mass_kg", "kg", 0.002, "mass of each pad (part of the extreme's mass)", lo=0.0,
          lo_open=True),
), doc="MuJoCo 3D contact of casings and pads")

CASING_HALF = (0.058870 / 2, 0.041 / 2, 0.046 / 2)     # [m] half sizes of a casing box
PAD_HALF_XY = (0.004, 0.006)                           # [m] 8 mm x 12 mm footprint
FRONT_PAD_HALF_Z = 0.0025                              # CS1 pad, 5 mm tall
REAR_PAD_HALF_Z = 0.0015                               # CS2 pad, 3 mm tall
#: MuJoCo contact impedance (dmin, dmax, width [m]): near 1, so a pad pressed by its CS sinks
#: micrometres, not the millimetre MuJoCo's default 0.9-0.95 allows, and a stuck contact
#: barely creeps
CONTACT_SOLIMP = "0.99 0.9999 0.0005"
#: impedance of the pad contacts (constant, MuJoCo's usual 0.95): their compliance is the
#: CS's, through the solref time constant of :func:`pad_time_constant`
CS_IMPEDANCE = 0.95
#: CS2 pad height above the ground at rest [m] when the scene has no cellular effect
DEFAULT_GAP_M = 0.002


class Contact3D:
    """Builds the MuJoCo model for a plant; see :meth:`build`."""

    def __init__(self, params: dict, context) -> None:
        import mujoco   # only scenes that ask for 3D contact import MuJoCo

        self.mujoco = mujoco
        self.params = params

    def build(self, plant, friction):
        """(MjModel, MjData) for ``plant`` with ``friction`` coefficients (the kinetic ones;
        the tier switches them), on the ground of the scene's ``incline`` (uphill along +x)."""
        p = self.params
        slope_rad = math.radians(plant.scene.effects.get("incline", {}).get("angle_deg", 0.0))
        cx, cz = CASING_HALF[0], CASING_HALF[2]
        gap = plant.cellular.gap if plant.cellular else DEFAULT_GAP_M
        k, c = plant.bellows.stiffness, plant.bellows.damping
        g = plant.scene.robot["gravity_m_s2"]
        gx, gz = -g * math.sin(slope_rad), -g * math.cos(slope_rad)
        rear = self._extreme("rear", plant.mass_rear, REAR_PAD_HALF_Z, gap,
                             p["cs2_stiffness_n_per_m"], friction)
        front = self._extreme("front", plant.mass_front, FRONT_PAD_HALF_Z, 0.0,
                              p["cs1_stiffness_n_per_m"], friction)
        xml = f"""
<mujoco model="worm">
  <option timestep="{p['timestep_s']}" integrator="{p['integrator']}" cone="elliptic"
          noslip_iterations="{p['noslip_iterations']}" gravity="{gx!r} 0 {gz!r}">
    <flag midphase="disable" energy="enable"/>
  </option>
  <default>
    <geom solref="{p['contact_time_constant_s']} 1" solimp="{CONTACT_SOLIMP}" condim="3"/>
  </default>
  <worldbody>
    <geom name="ground" type="plane" size="5 5 0.1" friction="0 0 0"/>
    <body name="rear" pos="{cx} 0 {cz}">{rear}</body>
    <body name="front" pos="{plant.rest_length - cx} 0 {cz}">{front}</body>
  </worldbody>
  <tendon>
    <fixed name="bellows" stiffness="{k}" damping="{c}">
      <joint joint="front_x" coef="1"/>
      <joint joint="rear_x" coef="-1"/>
    </fixed>
  </tendon>
</mujoco>"""
        model = self.mujoco.MjModel.from_xml_string(xml)
        return model, self.mujoco.MjData(model)

    def _extreme(self, name: str, mass: float, pad_half_z: float, pad_lift: float,
                 cs_stiffness: float, friction) -> str:
        """Joints, casing and CS-driven pad of one extreme (MJCF body content); ``mass`` [kg]
        in total, ``pad_lift`` [m] the pad's height above the casing's bottom at rest,
        ``cs_stiffness`` [N/m] the CS's vertical stiffness (the pad actuator's gain)."""
        cx, cy, cz = CASING_HALF
        pad_mass = self.params["pad_mass_kg"]
        if mass - pad_mass <= 0:
            raise ValueError(f"contact3d.pad_mass_kg: must be below the {name} extreme's mass "
                             f"({mass} kg)")
        time_constant = pad_time_constant(cs_stiffness, mass)
        return f"""
      <joint name="{name}_x" type="slide" axis="1 0 0"/>
      <joint name="{name}_z" type="slide" axis="0 0 1"/>
      <geom name="{name}_casing" type="box" size="{cx} {cy} {cz}" mass="{mass - pad_mass}"
            friction="{friction.casing[1]} 0 0"/>
      <geom name="{name}_pad" type="box" size="{PAD_HALF_XY[0]} {PAD_HALF_XY[1]} {pad_half_z}"
            pos="0 0 {-cz + pad_lift + pad_half_z}" mass="{pad_mass}" friction="{friction.pad[1]} 0 0"
            solref="{time_constant!r} 1" solimp="{CS_IMPEDANCE} {CS_IMPEDANCE} 0.001"/>"""


def pad_time_constant(cs_stiffness: float, mass: float) -> float:
    """MuJoCo solref time constant [s] of a pad contact that makes it as compliant as the CS.

    With a constant impedance ``d`` and damping ratio 1, a MuJoCo soft contact holding a
    steady load ``W`` on the mass ``m`` behind it sinks ``r = (1 - d) tau^2 W / m``; equating
    that with the CS's compression ``W / k`` gives ``tau = sqrt(m / ((1 - d) k))``: 7.0 ms for
    CS2 (20.2 kN/m) under a 0.05 kg extreme. The contact then follows MuJoCo's critically
    damped reference response at that time constant: the CS is taken as critically damped
    (assumption; TPU lattices ring little).
    """
    return math.sqrt(mass / ((1.0 - CS_IMPEDANCE) * cs_stiffness))
