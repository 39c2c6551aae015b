"""3D contact: the casings and pads as MuJoCo boxes on a ground plane (used by tier L3).

Importing this module is light; building the effect imports MuJoCo, so only a scene that
lists ``contact3d`` pays for it. Geometry (paper): casings 58.87 x 41 x 46 mm, pads 8 mm
long and 12 mm wide (the CS thickness), CS1's 5 mm and CS2's 3 mm tall, under the middle of
each casing. The pads are kinematic: the cellular effect sets their height every step, and
the contact solver decides what carries the weight. MuJoCo has one friction coefficient per
contact: the kinetic one is used (sliding is what costs distance). Each extreme may move
along x and z (no pitch, no roll: the robot crawls straight); the bellows are a fixed
tendon (front x - rear x = elongation) with the stack's stiffness and damping.
"""

from __future__ import annotations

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
    Param("pad_mass_kg", "kg", 0.002, "mass of each pad (part of the extreme's mass)", lo=0.0,
          lo_open=True),
), doc="MuJoCo 3D contact of casings and pads")

CASING_HALF = (0.058870 / 2, 0.041 / 2, 0.046 / 2)     # [m] half sizes of a casing box
PAD_HALF_XY = (0.004, 0.006)                           # [m] 8 mm x 12 mm footprint
FRONT_PAD_HALF_Z = 0.0025                              # CS1 pad, 5 mm tall
REAR_PAD_HALF_Z = 0.0015                               # CS2 pad, 3 mm tall


class Contact3D:
    """Builds the MuJoCo model for a plant; see :meth:`build`."""

    def __init__(self, params: dict, context) -> None:
        import mujoco   # only scenes that ask for 3D contact import MuJoCo

        self.mujoco = mujoco
        self.params = params

    def build(self, plant, friction):
        """(MjModel, MjData) for ``plant`` with ``friction`` coefficients."""
        p = self.params
        cx, cz = CASING_HALF[0], CASING_HALF[2]
        gap = plant.cellular.gap if plant.cellular else 0.002
        k, c = plant.bellows.stiffness, plant.bellows.damping
        rear = self._extreme("rear", plant.mass_rear, REAR_PAD_HALF_Z, gap, friction)
        front = self._extreme("front", plant.mass_front, FRONT_PAD_HALF_Z, 0.0, friction)
        xml = f"""
<mujoco model="worm">
  <option timestep="{p['timestep_s']}" integrator="{p['integrator']}" cone="elliptic"
          gravity="0 0 {-plant.scene.robot['gravity_m_s2']}">
    <flag midphase="disable"/>
  </option>
  <default>
    <geom solref="{p['contact_time_constant_s']} 1" solimp="0.95 0.99 0.0005" condim="3"/>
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

    def _extreme(self, name: str, mass: float, pad_half_z: float, pad_lift: float, friction) -> str:
        """Joints, casing and pad of one extreme (MJCF body content); ``mass`` [kg] in total,
        ``pad_lift`` [m] the pad's height above the casing's bottom at rest."""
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
      <geom name="{name}_pad" type="box" size="{PAD_HALF_XY[0]} {PAD_HALF_XY[1]} {pad_half_z}"
            pos="0 0 {-cz + pad_lift + pad_half_z}" mass="{pad_mass}" friction="{friction.pad[1]} 0 0"/>"""
