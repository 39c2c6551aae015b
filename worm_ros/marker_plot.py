"""Draw the robot a bag recorded, as RViz or Foxglove would: markers and tf frames in 3D.

A small stand-in for Foxglove's 3D panel (which cannot be installed on a headless build
machine) for the README's picture and for a quick look at a bag: it decodes the bag's
``visualization_msgs/MarkerArray`` and ``tf2_msgs/TFMessage`` topics from the definitions
stored in the bag (rosbags), and draws the marker arrays at a few instants (the first, the
longest body, the last) with matplotlib's 3D axes: cubes and cylinders posed by their marker
poses, each ``tf`` frame as an x (red), y (green), z (blue) triad with its name, on the ground
plane of ``world``. Only the marker types the twin publishes (CUBE, CYLINDER) are drawn.

Usage: ``python -m worm_ros.marker_plot runs/<run>/bag --out markers.png``
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

MARKER_TYPE = 'visualization_msgs/msg/MarkerArray'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
CUBE, CYLINDER = 1, 3            # visualization_msgs/Marker types
CYLINDER_SIDES = 24
TRIAD_LENGTH_M = 0.03
MARKER_TOPIC_HINT = 'worm/markers (MarkerArray) and tf (TFMessage)'


def read_robot(bag: Path) -> tuple[list, dict[int, dict]]:
    """The bag's marker arrays, and its transforms by stamp [ns] as {child: (parent, x, y, z)}
    (from the first topic of each type). Raises ValueError naming what the bag lacks."""
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        by_type: dict[str, list] = {}
        for connection in reader.connections:
            by_type.setdefault(connection.msgtype, []).append(connection)
        missing = [t for t in (MARKER_TYPE, TF_TYPE) if t not in by_type]
        if missing:
            raise ValueError(f'{bag}: no {" and no ".join(missing)} topic in the bag')
        arrays, frames = [], {}
        chosen = [by_type[MARKER_TYPE][0], by_type[TF_TYPE][0]]
        for connection, _, raw in reader.messages(connections=chosen):
            message = reader.deserialize(raw, connection.msgtype)
            if connection.msgtype == MARKER_TYPE:
                if message.markers:
                    arrays.append(message)
                continue
            for t in message.transforms:
                stamp = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
                v = t.transform.translation
                frames.setdefault(stamp, {})[t.child_frame_id] = (t.header.frame_id, v.x, v.y, v.z)
    if not arrays:
        raise ValueError(f'{bag}: the marker topic holds no markers')
    return arrays, frames


def stamp_ns(array) -> int:
    stamp = array.markers[0].header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def rotation(q) -> np.ndarray:
    """The rotation matrix of a unit quaternion message."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def marker_faces(marker) -> list[np.ndarray]:
    """The polygons (each k x 3, world [m]) of a CUBE or CYLINDER marker; [] for other types."""
    s = np.array([marker.scale.x, marker.scale.y, marker.scale.z]) / 2
    if marker.type == CUBE:
        corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * s
        faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4],
                 [1, 3, 7, 5]]
        local = [corners[f] for f in faces]
    elif marker.type == CYLINDER:
        angle = np.linspace(0, 2 * np.pi, CYLINDER_SIDES, endpoint=False)
        ring = np.column_stack((np.cos(angle) * s[0], np.sin(angle) * s[1]))
        bottom = np.column_stack((ring, np.full(len(ring), -s[2])))
        top = np.column_stack((ring, np.full(len(ring), s[2])))
        local = [bottom, top] + [np.array([bottom[i], bottom[i - 1], top[i - 1], top[i]])
                                 for i in range(len(ring))]
    else:
        return []
    turn = rotation(marker.pose.orientation)
    p = marker.pose.position
    origin = np.array([p.x, p.y, p.z])
    return [poly @ turn.T + origin for poly in local]


def pick_instants(arrays: list) -> list:
    """The first array, the one with the longest bellows, and the last (distinct ones)."""
    def bellows_length(array) -> float:
        return max((m.scale.z for m in array.markers if m.ns == 'bellows'), default=0.0)
    chosen = [arrays[0], max(arrays, key=bellows_length), arrays[-1]]
    out = []
    for array in chosen:
        if all(array is not a for a in out):
            out.append(array)
    return out


def draw_instant(ax, array, frames: dict[int, dict], t0_ns: int) -> None:
    """One marker array and the tf frames of its stamp on 3D axes ``ax``."""
    faces, colours = [], []
    for marker in array.markers:
        drawn = marker_faces(marker)
        faces += drawn
        colours += [(marker.color.r, marker.color.g, marker.color.b, marker.color.a)] * len(drawn)
    # one collection, so that matplotlib orders every face by depth, across markers
    ax.add_collection3d(Poly3DCollection(faces, facecolors=colours,
                                         edgecolors=(0.2, 0.2, 0.2, 0.4), linewidths=0.3))
    xs = np.concatenate([f[:, 0] for f in faces])
    lo, hi = xs.min() - 0.02, xs.max() + 0.02
    grid = np.arange(np.floor(lo * 100) / 100, hi, 0.01)
    ax.add_collection3d(Line3DCollection([[(x, -0.04, 0), (x, 0.04, 0)] for x in grid],
                                         colors=(0.6, 0.6, 0.6, 0.6), linewidths=0.4))
    stamp = stamp_ns(array)
    # the transforms nearest the array's stamp (both are published together; the recorder
    # may have caught only one of a pair)
    named = dict(frames[min(frames, key=lambda t: abs(t - stamp))]) if frames else {}
    named.setdefault('world', ('', 0.0, 0.0, 0.0))
    for child, (_, x, y, z) in named.items():
        if not lo <= x <= hi:
            continue
        for axis, colour in zip(np.eye(3), ('tab:red', 'tab:green', 'tab:blue')):
            end = np.array([x, y, z]) + TRIAD_LENGTH_M * axis
            ax.plot([x, end[0]], [y, end[1]], [z, end[2]], color=colour, lw=1.5)
        ax.text(x, y - 0.01, z + (0.065 if child == 'world' else 0.055), child, fontsize=7,
                ha='center')
    bellows = next((m.scale.z for m in array.markers if m.ns == 'bellows'), 0.0)
    ax.text2D(0.5, 0.86, f't = {(stamp - t0_ns) * 1e-9:.2f} s   bellows {bellows * 1e3:.1f} mm',
              transform=ax.transAxes, ha='center', fontsize=9)
    ax.set_xlim(lo, hi)
    ax.set_ylim(-0.05, 0.05)
    ax.set_zlim(0.0, 0.08)
    ax.set_box_aspect((hi - lo, 0.1, 0.08), zoom=1.12)
    ax.view_init(elev=20, azim=-60)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_pane_color((1.0, 1.0, 1.0, 0.0))
    ax.set_xlabel('x [m]', fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_yticks([])
    ax.set_zticks([])


def plot_bag(bag: Path, out: Path) -> Path:
    """Draw the bag's robot at a few instants into the image ``out``; return ``out``."""
    arrays, frames = read_robot(bag)
    instants = pick_instants(arrays)
    figure = plt.figure(figsize=(3.6 * len(instants), 2.7), dpi=120)
    t0 = stamp_ns(arrays[0])
    for n, array in enumerate(instants):
        draw_instant(figure.add_subplot(1, len(instants), n + 1, projection='3d'), array,
                     frames, t0)
    figure.suptitle(f'{MARKER_TOPIC_HINT} in frame world, from {bag}; pads: green engaged, '
                    'grey released, red slipping', fontsize=9, y=0.97)
    figure.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=1.0, wspace=0.0)
    figure.savefig(out)
    plt.close(figure)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m worm_ros.marker_plot',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('bag', type=Path, help='a bag folder recorded with the twin running')
    parser.add_argument('--out', type=Path, required=True, help='image to write (.png, .svg)')
    args = parser.parse_args(argv)
    if not args.bag.is_dir():
        print(f'error: bag: {args.bag} is not a bag folder', file=sys.stderr)
        return 2
    try:
        print(plot_bag(args.bag, args.out))
    except ValueError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
