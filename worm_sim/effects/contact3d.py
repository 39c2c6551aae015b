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

**Pads.** Each pad hangs from its extreme on a vertical slide joint, the cellular structure,
driven by a MuJoCo position actuator of finite gain: the CS's FE vertical stiffness (CS2 20.2
kN/m, CS1 16.4 kN/m for the 2x2 structures with 1.5 mm struts) pulls the pad toward the CS
output the tier asks for, with damping critical for the extreme standing on it,
``2 sqrt(k m)``. So the load a pad puts on the ground is what the weight gives through the CS
spring (the CS compressed by load / k), not a prescribed overlap. The tier swaps the pads at
once when the phase turns, handing each end's load from one surface to the other with the new
pad already compressed by weight / k (``MujocoTier._swap_pads``): driven there through the
actuator instead, the pad would land at speed and throw its end off the ground. The CS joint has an
armature equal to the extreme's mass, a numerical inertia of the CS's own motion (it adds no
weight): MuJoCo's soft contact scales its stiffness with the effective mass it sees, and
with the 2 g pad alone the pad contact was far softer than the CS and hopped; with it the
pad contact sees the load it carries, and the explicit actuator stiffness is stable at 1 ms
(``h^2 k / (m + h c)`` about 0.2; implicitfast takes the damping implicitly).

**Friction.** MuJoCo has one coefficient per contact; the tier sets it every step to the
static coefficient of an end at rest and the kinetic one of an end that slides (as L2
does). MuJoCo's soft friction cone lets a stuck contact creep in proportion to its load;
the ``noslip`` post-solver (``noslip_iterations``) removes most of that creep.
"""

from __future__ import annotations

import math

from ..params import Param, ParamGroup
from ..robot import CASING_SIZE_M, FRONT_PAD_HEIGHT_M, PAD_FOOTPRINT_M, REAR_PAD_HEIGHT_M

PARAMS = ParamGroup("contact3d", (
    Param("timestep_s", "s", 1e-3, "MuJoCo time step", lo=1e-5, hi=0.01),
    Param("contact_time_constant_s", "s", 4e-3,
          "contact stiffness as MuJoCo solref time constant (>= 2 steps)", lo=1e-4, hi=0.1),
    Param("integrator", "-", "implicitfast", "MuJoCo integrator", kind=str,
          choices=("Euler", "implicit", "implicitfast", "RK4")),
    Param("cs_time_constant_s", "s", 0.0,
          "0: the CS transit is instantaneous (as L1/L2), each end's load handed from one "
          "surface to the other; > 0: the pads follow the CS output through this lag (it throws "
          "the landing end off the ground: L3 then refuses slopes)",
          lo=0.0),
    Param("noslip_iterations", "1", 10,
          "MuJoCo noslip iterations: remove the soft friction cone's creep (0 = creep)",
          kind=int, lo=0, hi=1000),
    Param("cs1_stiffness_n_per_m", "N/m", 16.4e3,
          "front CS1 vertical stiffness (FE, 2x2 cells, 1.5 mm struts)", lo=0.0, lo_open=True),
    Param("cs2_stiffness_n_per_m", "N/m", 20.2e3,
          "rear CS2 vertical stiffness (FE, 2x2 cells, 1.5 mm struts)", lo=0.0, lo_open=True),
    Param("pad_mass_kg", "kg", 0.002, "mass of each pad (part of the extreme's mass)", lo=0.0,
          lo_open=True),
), doc="MuJoCo 3D contact of casings and pads")

CASING_HALF = tuple(s / 2 for s in CASING_SIZE_M)     # [m] half sizes of a casing box
PAD_HALF_XY = tuple(s / 2 for s in PAD_FOOTPRINT_M)    # [m] 8 mm x 12 mm footprint
FRONT_PAD_HALF_Z = FRONT_PAD_HEIGHT_M / 2              # CS1 pad, 5 mm tall
REAR_PAD_HALF_Z = REAR_PAD_HEIGHT_M / 2                # CS2 pad, 3 mm tall
#: MuJoCo contact impedance (dmin, dmax, width [m])
CONTACT_SOLIMP = "0.95 0.99 0.0005"


class Contact3D:
    """Builds the MuJoCo model for a plant (the plant's ``contact_model`` role); see :meth:`build`."""

    ROLE = "contact_model"

    def __init__(self, params: dict, context) -> None:
        import mujoco   # only scenes that ask for 3D contact import MuJoCo

        self.mujoco = mujoco
        self.params = params
        self.cs_time_constant_s = params["cs_time_constant_s"]

    def build(self, plant):
        """(MjModel, MjData) for ``plant``: its ground's friction coefficients (the kinetic
        ones; the tier switches them), its masses, on its slope (uphill along +x)."""
        p = self.params
        friction = plant.ground
        slope_rad = plant.slope_rad
        cx, cz = CASING_HALF[0], CASING_HALF[2]
        gap = plant.anchoring.gap_m
        k, c = plant.actuator.stiffness, plant.actuator.damping
        g = plant.scene.robot["gravity_m_s2"]
        gx, gz = -g * math.sin(slope_rad), -g * math.cos(slope_rad)
        rear = self._extreme("rear", plant.mass_rear, REAR_PAD_HALF_Z, gap, friction)
        front = self._extreme("front", plant.mass_front, FRONT_PAD_HALF_Z, 0.0, friction)
        actuators = "".join(
            self._cs_actuator(name, p[key], mass) for name, key, mass in
            (("front", "cs1_stiffness_n_per_m", plant.mass_front),
             ("rear", "cs2_stiffness_n_per_m", plant.mass_rear)))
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
  <actuator>{actuators}
  </actuator>
</mujoco>"""
        model = self.mujoco.MjModel.from_xml_string(xml)
        return model, self.mujoco.MjData(model)

    @staticmethod
    def _cs_actuator(name: str, stiffness: float, mass: float) -> str:
        """Position actuator of the ``name`` CS: gain ``stiffness`` [N/m], damping critical for
        the extreme's ``mass`` [kg] standing on it."""
        damping = 2.0 * math.sqrt(stiffness * mass)
        return f"""
    <position name="{name}_cs" joint="{name}_cs" kp="{stiffness!r}" kv="{damping!r}"/>"""

    def _extreme(self, name: str, mass: float, pad_half_z: float, pad_lift: float, friction) -> str:
        """Joints, casing and CS-mounted pad of one extreme (MJCF body content); ``mass`` [kg] in
        total, ``pad_lift`` [m] the pad's height above the casing's bottom at rest (CS joint 0)."""
        cx, cy, cz = CASING_HALF
        pad_mass = self.params["pad_mass_kg"]
        if mass - pad_mass <= 0:
            raise ValueError(f"contact3d.pad_mass_kg: must be below the {name} extreme's mass "
                             f"({mass} kg)")
        return f"""
      <joint name="{name}_x" type="slide" axis="1 0 0"/>
      <joint name="{name}_z" type="slide" axis="0 0 1"/>
      <geom name="{name}_casing" type="box" size="{cx} {cy} {cz}" mass="{mass - pad_mass}"
            friction="{friction.casing[1]} 0 0"/>
      <body name="{name}_cs_body" pos="0 0 {-cz + pad_lift + pad_half_z}">
        <joint name="{name}_cs" type="slide" axis="0 0 1" armature="{mass!r}"/>
        <geom name="{name}_pad" type="box" size="{PAD_HALF_XY[0]} {PAD_HALF_XY[1]} {pad_half_z}"
              mass="{pad_mass}" friction="{friction.pad[1]} 0 0"/>
      </body>"""

