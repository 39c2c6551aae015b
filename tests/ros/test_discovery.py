"""PeerHandshake: a lost answer is asked for again, and an absent peer is never called."""
import pytest
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node

from worm_ros.discovery import PeerHandshake

pytestmark = pytest.mark.ros


class ForgetfulPeer(Node):
    """Serves get_parameters but drops its first reply, as DDS drops a reply sent before the
    caller's reply reader is discovered."""

    def __init__(self, **kwargs) -> None:
        super().__init__('forgetful_peer', start_parameter_services=False, **kwargs)
        self.requests = 0
        service = self.create_service(GetParameters, 'forgetful_peer/get_parameters',
                                      lambda request, response: response)
        send = service.send_response

        def send_all_but_the_first(response, header) -> None:
            self.requests += 1
            if self.requests > 1:
                send(response, header)
        service.send_response = send_all_but_the_first


def test_a_lost_answer_is_asked_for_again(ros):
    peer = ros.add(ForgetfulPeer)
    handshake = PeerHandshake(ros.probe, 'forgetful_peer')
    ros.wait_for(handshake, 30.0, 'the peer to answer a repeated request')
    assert peer.requests == handshake.requests == 2


def test_a_peer_that_is_not_there_is_never_called(ros):
    handshake = PeerHandshake(ros.probe, 'nobody_here')
    with pytest.raises(AssertionError, match='nobody_here'):
        ros.wait_for(handshake, 2.0 * PeerHandshake.RETRY_S, 'nobody_here')
    assert handshake.requests == 0
