"""The L3 MuJoCo scene drawn offscreen, from the robot's right side (x to the right, z up).

MuJoCo draws the model's own geoms (casings, pads, ground); this view adds what the model has
no geom for, as decorations of the scene that never touch the physics: the bellows as a
cylinder between the casings' inner faces, and a grid board on the ground (a line every 10 mm,
a longer one every 50 mm, as on the paper's test board). Pads and casings take the colours of
``worm_sim.shapes``. Import this module only after ``worm_sim.render.gl.select_backend()``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ..robot import BELLOWS_DIAMETER_M, CASING_SIZE_M
from ..shapes import BELLOWS_RGBA, CASING_RGBA, GRID_MAJOR_EVERY, GRID_STEP_M, pad_rgba

#: Camera elevation [deg]: from above enough that the ground fills the frame (no horizon).
ELEVATION_DEG = -24.0
#: The headlight (the model has no light): ambient and diffuse intensity.
HEADLIGHT_AMBIENT, HEADLIGHT_DIFFUSE = 0.45, 0.6
GROUND_RGBA = (0.93, 0.92, 0.88, 1.0)
GRID_RGBA = (0.55, 0.55, 0.55, 1.0)
GRID_MAJOR_RGBA = (0.25, 0.25, 0.25, 1.0)
LINE_WIDTH_M = 0.0004


class MujocoView:
    """Renders the MuJoCo model of an L3 tier ``tier`` at ``width`` x ``height`` pixels, with
    ``view_width_m`` of ground across the frame."""

    kind = "mujoco"

    def __init__(self, tier, width: int, height: int, view_width_m: float) -> None:
        self.model, self.data = tier.model, tier.data
        model = self.model
        visual = model.vis.global_
        visual.offwidth, visual.offheight = max(visual.offwidth, width), max(visual.offheight, height)
        model.vis.headlight.ambient[:] = HEADLIGHT_AMBIENT
        model.vis.headlight.diffuse[:] = HEADLIGHT_DIFFUSE
        self.width, self.height = width, height
        self._renderer = mujoco.Renderer(model, height, width)
        mujoco.mj_forward(model, self.data)   # the poses of a model not stepped yet
        self._tan_half_fovy = math.tan(math.radians(visual.fovy) / 2)
        half_height_m = view_width_m * height / width / 2
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = 90.0, ELEVATION_DEG
        self.camera.distance = half_height_m / self._tan_half_fovy
        self._pads = {model.geom(f"{end}_pad").id: end for end in ("front", "rear")}
        self._casings = {model.geom(f"{end}_casing").id for end in ("front", "rear")}
        self._ground = model.geom("ground").id
        self._view_width_m = view_width_m

    def draw(self, state, center_x_m: float) -> np.ndarray:
        """The frame (height x width x 3, uint8) of the model's current data, the camera's
        centre at world x ``center_x_m``; ``state`` (a TwinState) gives the pads' colours."""
        camera = self.camera
        camera.lookat[:] = (center_x_m, 0.0, CASING_SIZE_M[2] / 2)
        self._renderer.update_scene(self.data, camera)
        scene = self._renderer.scene
        anchors = {"front": (state.front_anchor, state.front_slipping),
                   "rear": (state.rear_anchor, state.rear_slipping)}
        for geom in scene.geoms[:scene.ngeom]:
            if geom.objtype != mujoco.mjtObj.mjOBJ_GEOM:
                continue
            if geom.objid in self._pads:
                geom.rgba[:] = pad_rgba(*anchors[self._pads[geom.objid]])
            elif geom.objid in self._casings:
                geom.rgba[:] = CASING_RGBA
            elif geom.objid == self._ground:
                geom.rgba[:] = GROUND_RGBA
        self._add_bellows(scene)
        self._add_grid(scene, center_x_m)
        return self._renderer.render().copy()

    def _add_geom(self, scene, geom_type, size, pos, rgba) -> mujoco.MjvGeom | None:
        if scene.ngeom >= scene.maxgeom:
            return None
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, geom_type, np.asarray(size, float), np.asarray(pos, float),
                            np.eye(3).ravel(), np.asarray(rgba, np.float32))
        scene.ngeom += 1
        return geom

    def _add_bellows(self, scene) -> None:
        half = CASING_SIZE_M[0] / 2
        rear = self.data.body("rear").xpos + (half, 0.0, 0.0)
        front = self.data.body("front").xpos - (half, 0.0, 0.0)
        if front[0] <= rear[0]:
            return
        geom = self._add_geom(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, (0.01, 0.01, 0.01),
                              (0, 0, 0), BELLOWS_RGBA)
        if geom is not None:
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CYLINDER, BELLOWS_DIAMETER_M / 2,
                                 rear, front)

    def _add_grid(self, scene, center_x_m: float) -> None:
        """Lines across the ground (along y) every GRID_STEP_M over the visible width."""
        half_width = CASING_SIZE_M[1] / 2
        first = math.floor((center_x_m - self._view_width_m) / GRID_STEP_M)
        last = math.ceil((center_x_m + self._view_width_m) / GRID_STEP_M)
        for n in range(first, last + 1):
            major = n % GRID_MAJOR_EVERY == 0
            reach = 2.5 * half_width if major else 1.5 * half_width
            self._add_geom(scene, mujoco.mjtGeom.mjGEOM_BOX,
                           (LINE_WIDTH_M * (2 if major else 1), reach, 1e-5),
                           (n * GRID_STEP_M, 0.0, 1e-5),
                           GRID_MAJOR_RGBA if major else GRID_RGBA)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel (column, row) of world ``points`` (n x 3 [m]) in the last frame drawn."""
        cameras = self._renderer.scene.camera          # the two eyes; a mono frame is between
        cam = cameras[0]
        pos = (np.asarray(cameras[0].pos, float) + np.asarray(cameras[1].pos, float)) / 2
        forward = np.asarray(cam.forward, float)
        up = np.asarray(cam.up, float)
        right = np.cross(forward, up)
        rel = np.asarray(points, float) - pos
        depth = rel @ forward
        x_ndc = (rel @ right) / (depth * self._tan_half_fovy * self.width / self.height)
        y_ndc = (rel @ up) / (depth * self._tan_half_fovy)
        return np.column_stack(((x_ndc + 1) / 2 * self.width, (1 - y_ndc) / 2 * self.height))
