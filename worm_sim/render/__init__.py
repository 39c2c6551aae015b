"""Rendered crawls: a twin run through the gait, drawn frame by frame from the robot's side.

:func:`render_crawl` steps a twin in closed loop with the gait sequencer (as ``run`` does) and
draws a frame every ``1 / fps`` s of sim time: with MuJoCo, offscreen (``view="3d"``, tier L3,
EGL or OSMesa picked by :mod:`worm_sim.render.gl`), or in 2D with matplotlib from any tier's
state (``view="2d"``). Each frame carries a caption band (:mod:`~worm_sim.render.overlay`).

The view follows the robot as a camera operator would: it stays still while the robot's
middle is within :data:`FOLLOW_MARGIN` of the view's width from the view's centre, and pans
with the robot beyond that, so the robot never leaves the frame and the ground's grid board
shows the crawl. MuJoCo is imported only by the 3D view, after the GL backend is chosen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..gait import GaitSequencer
from ..robot import CASING_SIZE_M
from ..runner import gait_config
from ..scene import Scene
from ..twin import Twin
from ..vocabulary import actuation
from .overlay import Caption, band_height_px, draw_caption

#: Ground shown across the frame, in rest lengths of the robot.
VIEW_WIDTH_RESTS = 2.2
#: The camera pans once the robot's middle is this fraction of the view's width off its centre.
FOLLOW_MARGIN = 0.12
#: The gait's control period [s] (the ``run`` command's default).
CONTROL_DT_S = 0.01
VIEWS = ("3d", "2d")


@dataclass
class Rendering:
    """Frames (H x W x 3 uint8, captioned), their sim times [s], the robot's bounding box in
    each as pixels (left, top, right, bottom), and the caption band's box."""

    frames: list[np.ndarray] = field(default_factory=list)
    times_s: list[float] = field(default_factory=list)
    robot_boxes_px: list[tuple[float, float, float, float]] = field(default_factory=list)
    caption_box_px: tuple[int, int, int, int] = (0, 0, 0, 0)
    view: str = ""
    gl_backend: str = ""
    fault: str = ""
    stable: bool = True


class FollowCamera:
    """The x [m] the view is centred on, following a robot with a dead zone of ``margin_m``."""

    def __init__(self, center_x_m: float, margin_m: float) -> None:
        self.center_x_m = center_x_m
        self.margin_m = margin_m

    def follow(self, robot_x_m: float) -> float:
        offset = robot_x_m - self.center_x_m
        if abs(offset) > self.margin_m:
            self.center_x_m = robot_x_m - math.copysign(self.margin_m, offset)
        return self.center_x_m


def default_view(tier: str) -> str:
    """The view a tier is drawn in by default: MuJoCo for L3, 2D for the others."""
    return "3d" if tier == "L3" else "2d"


def _check(name: str, value, lo: float, hi: float, kind=int) -> None:
    if isinstance(value, bool) or not isinstance(value, kind) or not lo <= value <= hi:
        raise ValueError(f"{name}: must be {'a whole number' if kind is int else 'a number'} "
                         f"from {lo:g} to {hi:g}, got {value!r}")


def robot_box_corners(state) -> np.ndarray:
    """The 8 corners (8 x 3 [m]) of a box around the whole robot of ``state``."""
    _, width, height = CASING_SIZE_M
    xs = (state.rear_position_m, state.front_position_m)
    return np.array([(x, y, z) for x in xs for y in (-width / 2, width / 2)
                     for z in (0.0, height + 0.01)])


def render_crawl(scene: Scene, tier: str, cycles: int, width: int = 640, height: int = 360,
                 fps: float = 30.0, max_frames: int | None = None,
                 view: str | None = None) -> Rendering:
    """Crawl ``cycles`` gait cycles of ``scene`` with ``tier`` and draw it (see the module doc).

    ``max_frames`` stops after that many frames. Raises ValueError naming a bad argument and
    ``gl.GLUnavailableError`` when the 3D view has no offscreen OpenGL.
    """
    _check("cycles", cycles, 1, 10_000)
    _check("width", width, 64, 4096)
    _check("height", height, 64, 4096)
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 1 <= fps <= 120:
        raise ValueError(f"fps: must be a number from 1 to 120, got {fps!r}")
    if max_frames is not None:
        _check("frames", max_frames, 1, 1_000_000)
    view = view or default_view(tier)
    if view not in VIEWS:
        raise ValueError(f"view: must be one of {', '.join(VIEWS)}, got {view!r}")
    if view == "3d" and tier != "L3":
        raise ValueError(f"view: the 3d view is MuJoCo's, tier L3 only (tier {tier}: use 2d)")
    out = Rendering(view=view)
    # MuJoCo takes its GL platform when imported, which a scene with contact3d does; without
    # it, the twin (or L3 refusing the scene) imports nothing, and GL is not needed
    if view == "3d" and "contact3d" in scene.effects:
        from . import gl
        out.gl_backend = gl.select_backend()
    twin = Twin(scene, tier)
    view_width_m = VIEW_WIDTH_RESTS * twin.plant.rest_length
    if view == "3d":
        from .mujoco_view import MujocoView
        drawer = MujocoView(twin.tier, width, height, view_width_m)
    else:
        from .side_view import SideView
        drawer = SideView(width, height, view_width_m)
    band = band_height_px(height)
    out.caption_box_px = (0, 0, width, band)
    config = gait_config(scene)
    sequencer = GaitSequencer(config, cycles)
    state = twin.state
    step = sequencer.start(state.time_s, state.front_position_m, state.rear_position_m)
    start_front = state.front_position_m
    camera = FollowCamera((state.rear_position_m + state.front_position_m) / 2,
                          FOLLOW_MARGIN * view_width_m)

    def shoot() -> None:
        center = camera.follow((state.rear_position_m + state.front_position_m) / 2)
        frame = drawer.draw(state, center)
        corners = drawer.project(robot_box_corners(state))
        caption = Caption(state.time_s, min(step.cycle + 1, cycles), cycles, step.phase.name,
                          state.pressure_pa, config.target_pressure_pa,
                          state.front_position_m - start_front)
        out.frames.append(draw_caption(frame, caption))
        out.times_s.append(state.time_s)
        (left, top), (right, bottom) = corners.min(axis=0), corners.max(axis=0)
        out.robot_boxes_px.append((float(left), float(top), float(right), float(bottom)))

    frame_period = 1.0 / fps
    shoot()
    while not step.done and (max_frames is None or len(out.frames) < max_frames):
        state = twin.step(CONTROL_DT_S, *actuation(step.action, config.inflate_duty))
        if not state.stable:
            out.stable, out.fault = False, state.unstable_reason
            shoot()
            break
        step = sequencer.update(state.time_s, state.pressure_pa, state.elongation_m,
                                state.front_position_m, state.rear_position_m)
        if step.done or state.time_s >= len(out.frames) * frame_period - 1e-9:
            shoot()
    if step.fault:
        out.fault = step.fault
    return out
