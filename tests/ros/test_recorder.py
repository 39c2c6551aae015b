"""Bag round trip: what the recorder takes from the topics, rosbags' AnyReader gives back."""
import pytest
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from worm_msgs.msg import GaitStatus, ValveCommand

from worm_ros.params import ParameterError
from worm_ros.qos import RECORD_QOS
from worm_ros.recorder import RecorderNode

pytestmark = pytest.mark.ros
COUNT = 60


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_keeps_count_order_and_content(ros, tmp_path, storage):
    bag = tmp_path / 'bag'
    recorder = ros.add(RecorderNode, parameter_overrides=[
        Parameter('output', value=str(bag)), Parameter('storage', value=storage)])
    gait = ros.probe.create_publisher(GaitStatus, '/worm/gait', RECORD_QOS)
    valve = ros.probe.create_publisher(ValveCommand, '/worm/valve_command', RECORD_QOS)
    ros.wait_for(lambda: ros.probe.count_subscribers('/worm/gait') > 0
                 and ros.probe.count_subscribers('/worm/valve_command') > 0, 10.0,
                 'the recorder to subscribe')
    for i in range(COUNT):
        gait.publish(GaitStatus(phase=i % 5, cycle=i, distance=i * 1e-3))
        if i % 3 == 0:
            valve.publish(ValveCommand(action=i % 3))
    expected = COUNT + len(range(0, COUNT, 3))
    ros.wait_for(lambda: recorder.count == expected, 10.0, f'{expected} recorded messages')
    ros.remove(recorder)

    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections}['/worm/gait'] == \
            'worm_msgs/msg/GaitStatus'
        gait_conns = [c for c in reader.connections if c.topic == '/worm/gait']
        records = [reader.deserialize(raw, c.msgtype)
                   for c, _, raw in reader.messages(connections=gait_conns)]
        timestamps = [t for _, t, _ in reader.messages()]
        total = sum(1 for _ in reader.messages())
    assert total == expected
    assert [r.cycle for r in records] == list(range(COUNT))
    assert [r.phase for r in records] == [i % 5 for i in range(COUNT)]
    assert records[-1].distance == pytest.approx((COUNT - 1) * 1e-3)
    assert timestamps == sorted(timestamps)


def test_mcap_bag_is_self_describing_for_an_independent_reader(ros, tmp_path):
    """The mcap-ros2 reader knows nothing of worm_msgs: it decodes from the bag's schemas."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    bag = tmp_path / 'bag'
    recorder = ros.add(RecorderNode, parameter_overrides=[Parameter('output', value=str(bag))])
    gait = ros.probe.create_publisher(GaitStatus, '/worm/gait', RECORD_QOS)
    ros.wait_for(lambda: ros.probe.count_subscribers('/worm/gait') > 0, 10.0, 'subscription')
    for i in range(5):
        gait.publish(GaitStatus(phase=GaitStatus.DEFLATING, cycle=i))
    ros.wait_for(lambda: recorder.count == 5, 10.0, '5 recorded messages')
    ros.remove(recorder)
    [mcap_file] = bag.glob('*.mcap')
    with mcap_file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = [msg for _, _, _, msg in reader.iter_decoded_messages(topics=['/worm/gait'])]
    assert [m.cycle for m in decoded] == list(range(5))
    assert all(m.phase == GaitStatus.DEFLATING for m in decoded)


def test_existing_bag_is_never_overwritten(ros, tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(ParameterError, match='output'):
        ros.add(RecorderNode, parameter_overrides=[Parameter('output', value=str(tmp_path / 'bag'))])


def test_unknown_topic_is_refused_by_name(ros, tmp_path):
    with pytest.raises(ParameterError, match='topics'):
        ros.add(RecorderNode, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'bag')),
            Parameter('topics', value=['/worm/state', '/nope'])])
