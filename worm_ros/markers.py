"""The robot for RViz and Foxglove: ``worm/markers`` and ``tf`` from a WormState.

:func:`marker_array` draws the solids of ``worm_sim.shapes`` (two casings, the bellows at their
current length, the pads coloured by anchor state) as ``visualization_msgs/MarkerArray`` in the
fixed frame ``world`` (REP 103: x along the crawl, z up, the ground at z = 0).
:func:`transforms` gives ``world`` -> ``rear_extreme`` (origin at the rear edge of the rear
extreme, x = ``WormState.rear_position``) and ``world`` -> ``front_extreme`` (origin at the front
edge of the front extreme, x = ``front_position``), both on the ground and unrotated.

Both are stamped with the state's header stamp, so each marker array and transform pairs with
the ``worm/state`` message it was drawn from. :class:`RobotView` publishes them from a node.
Everything here is a pure function of the message except :class:`RobotView`.
"""
from __future__ import annotations

from geometry_msgs.msg import Pose, Quaternion, TransformStamped, Vector3
from rclpy.qos import QoSProfile
from std_msgs.msg import ColorRGBA
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray
from worm_msgs.msg import WormState

from worm_sim.shapes import robot_solids
from worm_ros import topics
from worm_ros.qos import STATE_QOS

WORLD_FRAME = 'world'
REAR_FRAME = 'rear_extreme'
FRONT_FRAME = 'front_extreme'
#: A marker cylinder's axis is its z: this turns z onto x (90 deg about y).
_Z_TO_X = Quaternion(x=0.0, y=0.7071067811865476, z=0.0, w=0.7071067811865476)
#: Marker namespace and id of each solid (one namespace per kind of part, id 0 rear, 1 front).
MARKER_IDS = {'rear_casing': ('casing', 0), 'front_casing': ('casing', 1),
              'bellows': ('bellows', 0), 'rear_pad': ('pad', 0), 'front_pad': ('pad', 1)}


def marker_array(state: WormState) -> MarkerArray:
    """The robot of ``state`` as markers in ``world`` (each replaces its previous one)."""
    engaged = WormState.ANCHOR_ENGAGED
    markers = []
    for solid in robot_solids(state.rear_position, state.front_position,
                              state.rear_anchor == engaged, state.front_anchor == engaged,
                              state.rear_slipping, state.front_slipping):
        marker = Marker(ns=MARKER_IDS[solid.name][0], id=MARKER_IDS[solid.name][1],
                        action=Marker.ADD, frame_locked=False)
        marker.header.stamp = state.header.stamp
        marker.header.frame_id = WORLD_FRAME
        x, y, z = solid.center
        marker.pose = Pose()
        marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = x, y, z
        if solid.shape == 'cylinder':
            marker.type = Marker.CYLINDER
            marker.pose.orientation = _Z_TO_X
            # scale: diameter in x and y, length along the marker's own z (the world's x)
            marker.scale = Vector3(x=solid.size[1], y=solid.size[2], z=solid.size[0])
        else:
            marker.type = Marker.CUBE
            marker.pose.orientation.w = 1.0
            marker.scale = Vector3(x=solid.size[0], y=solid.size[1], z=solid.size[2])
        marker.color = ColorRGBA(r=solid.rgba[0], g=solid.rgba[1], b=solid.rgba[2],
                                 a=solid.rgba[3])
        markers.append(marker)
    return MarkerArray(markers=markers)


def transforms(state: WormState) -> TFMessage:
    """``world`` -> ``rear_extreme`` and ``world`` -> ``front_extreme`` of ``state``."""
    out = []
    for child, x in ((REAR_FRAME, state.rear_position), (FRONT_FRAME, state.front_position)):
        transform = TransformStamped(child_frame_id=child)
        transform.header.stamp = state.header.stamp
        transform.header.frame_id = WORLD_FRAME
        transform.transform.translation.x = x
        transform.transform.rotation.w = 1.0
        out.append(transform)
    return TFMessage(transforms=out)


class RobotView:
    """Publishes the markers and transforms of the states a node hands it, at most one set
    every ``period_s`` of sim time (RViz and Foxglove need no more than a display's rate), with
    the QoS of the node's other streams (``qos``)."""

    def __init__(self, node, period_s: float, qos: QoSProfile = STATE_QOS) -> None:
        self._markers = node.create_publisher(MarkerArray, topics.MARKERS, qos)
        self._tf = node.create_publisher(TFMessage, topics.TF, qos)
        self._period_s = period_s
        self._next_s: float | None = None

    def publish(self, state: WormState, time_s: float) -> None:
        """Publish ``state``'s robot if ``period_s`` of sim time ``time_s`` [s] has passed."""
        if self._next_s is not None and time_s < self._next_s - 1e-9:
            return
        self._next_s = time_s + self._period_s
        self._markers.publish(marker_array(state))
        self._tf.publish(transforms(state))
