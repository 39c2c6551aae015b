"""The robot for RViz and Foxglove: the twin's markers and transforms, recorded and decoded."""
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from PIL import Image
from rclpy.parameter import Parameter
from worm_msgs.msg import ActuatorCommand, WormState

from worm_ros.bag import BagWriter, worm_typestore
from worm_ros.marker_plot import main as marker_plot_main, plot_bag, read_robot
from worm_ros.qos import STATE_QOS
from worm_ros.recorder import RecorderNode
from worm_ros.sim_node import WormSimNode
from worm_sim.robot import CASING_SIZE_M, REST_LENGTH_M

pytestmark = pytest.mark.ros
CASING_LENGTH_M = CASING_SIZE_M[0]
MARKER_PERIOD_S = 0.02


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def decoded(bag, topic: str) -> list:
    """Every message of ``topic`` in the bag's MCAP file, decoded by the mcap-ros2 reader from
    the schemas the bag stores (it knows nothing of worm_msgs or tf2_msgs)."""
    [mcap_file] = bag.glob('*.mcap')
    with mcap_file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [msg for _, _, _, msg in reader.iter_decoded_messages(topics=[topic])]


def test_recorded_markers_and_transforms_draw_the_state_they_are_stamped_with(ros, tmp_path):
    bag = tmp_path / 'bag'
    recorder = ros.add(RecorderNode, parameter_overrides=[
        Parameter('output', value=str(bag)),
        Parameter('topics', value=['worm/state', 'worm/markers', 'tf'])])
    states = ros.record(WormState, '/worm/state')
    twin = ros.add(WormSimNode, parameter_overrides=[
        Parameter('real_time_factor', value=2.0), Parameter('actuator_timeout_s', value=60.0),
        Parameter('marker_period_s', value=MARKER_PERIOD_S)])
    actuator = ros.probe.create_publisher(ActuatorCommand, '/worm/actuator', STATE_QOS)
    ros.wait_for(lambda: ros.probe.count_subscribers('/worm/actuator') > 0, what='the twin')
    ros.wait_for(lambda: states, what='the first /worm/state')
    # one stroke: pump until the bellows has stretched by more than 5 mm, then vent
    actuator.publish(ActuatorCommand(pump_duty=1.0, valve=ActuatorCommand.VALVE_CLOSED))
    ros.wait_for(lambda: states[-1].elongation > 5e-3, what='the bellows stretching 5 mm')
    actuator.publish(ActuatorCommand(pump_duty=0.0, valve=ActuatorCommand.VALVE_VENT))
    ros.wait_for(lambda: states[-1].pressure < 300.0, what='the vent emptying the bellows')
    ros.remove(twin)
    ros.remove(recorder)

    recorded_states = {stamp_ns(s.header): s for s in decoded(bag, '/worm/state')}
    arrays = decoded(bag, '/worm/markers')
    frames = decoded(bag, '/tf')
    # at 2x real time and one set per 20 ms of sim time: about one set per 10 ms of wall time
    assert len(arrays) > 20 and len(frames) > 20, (len(arrays), len(frames))
    # (the recorder may have met the marker publisher before the state publisher)
    first_state_ns = min(recorded_states)
    arrays = [a for a in arrays if stamp_ns(a.markers[0].header) >= first_state_ns]
    frames = [f for f in frames if stamp_ns(f.transforms[0].header) >= first_state_ns]
    lengths = []
    for array in arrays:
        by_name = {(m.ns, m.id): m for m in array.markers}
        assert set(by_name) == {('casing', 0), ('casing', 1), ('bellows', 0), ('pad', 0),
                                ('pad', 1)}
        stamp = stamp_ns(array.markers[0].header)
        assert all(stamp_ns(m.header) == stamp and m.header.frame_id == 'world'
                   for m in array.markers)
        state = recorded_states[stamp]  # every array was drawn from a recorded state
        bellows = by_name['bellows', 0]
        # the bellows' length is the cylinder's own z (turned onto the world's x)
        assert bellows.scale.z == pytest.approx(state.body_length - 2 * CASING_LENGTH_M,
                                                abs=1e-12)
        assert bellows.pose.position.x == pytest.approx(
            (state.rear_position + state.front_position) / 2, abs=1e-12)
        rear, front = by_name['casing', 0], by_name['casing', 1]
        assert rear.pose.position.x - rear.scale.x / 2 == pytest.approx(state.rear_position,
                                                                        abs=1e-12)
        assert front.pose.position.x + front.scale.x / 2 == pytest.approx(state.front_position,
                                                                          abs=1e-12)
        # the casings' inner faces are the bellows' ends: no gap, no overlap
        assert rear.pose.position.x + rear.scale.x / 2 == pytest.approx(
            bellows.pose.position.x - bellows.scale.z / 2, abs=1e-12)
        for pad, anchor in ((by_name['pad', 0], state.rear_anchor),
                            (by_name['pad', 1], state.front_anchor)):
            on_ground = pad.pose.position.z - pad.scale.z / 2 == pytest.approx(0.0, abs=1e-12)
            assert on_ground == (anchor == WormState.ANCHOR_ENGAGED)
        lengths.append(state.body_length)
    # the stroke is in the markers: the rest length, and the stretch past 5 mm as sampled every
    # 20 ms of sim time (the bellows stretch by up to ~0.5 mm in 20 ms while pumped)
    assert min(lengths) == pytest.approx(REST_LENGTH_M, abs=1e-4)
    assert max(lengths) - min(lengths) > 4e-3
    # the anchors swap over the stroke, so both pad colours appear on each pad
    assert len({(m.color.r, m.color.g, m.color.b) for a in arrays for m in a.markers
                if m.ns == 'pad'}) >= 2

    for message in frames:
        by_child = {t.child_frame_id: t for t in message.transforms}
        assert set(by_child) == {'rear_extreme', 'front_extreme'}
        assert {t.header.frame_id for t in message.transforms} == {'world'}
        state = recorded_states[stamp_ns(message.transforms[0].header)]
        assert by_child['rear_extreme'].transform.translation.x == state.rear_position
        assert by_child['front_extreme'].transform.translation.x == state.front_position
        assert by_child['front_extreme'].transform.rotation.w == 1.0

    # the README's picture of a bag: rosbags reads the same markers, and they are drawn
    plotted_arrays, plotted_frames = read_robot(bag)
    assert len(plotted_arrays) == len(decoded(bag, '/worm/markers'))
    assert len(plotted_frames) == len(decoded(bag, '/tf'))
    with Image.open(plot_bag(bag, tmp_path / 'markers.png')) as image:
        pixels = np.asarray(image.convert('RGB'))
    # the engaged pads are in the picture, in their green (seen through the casing)
    assert (np.abs(pixels - (38, 166, 64)) < 40).all(axis=2).any()


def test_a_bag_without_the_robot_is_refused_by_name(tmp_path, capsys):
    bag = tmp_path / 'bag'
    BagWriter(bag, 'mcap', {'/worm/gait': 'worm_msgs/msg/GaitStatus'}, worm_typestore()).close()
    assert marker_plot_main([str(bag), '--out', str(tmp_path / 'markers.png')]) == 2
    error = capsys.readouterr().err
    assert 'visualization_msgs/msg/MarkerArray' in error and 'tf2_msgs/msg/TFMessage' in error
    assert not (tmp_path / 'markers.png').exists()
