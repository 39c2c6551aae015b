"""Host side of the pump-driver link (docs/protocol.md): the codec and the link. No ROS."""
from worm_ros.pump_link.codec import Fault, State
from worm_ros.pump_link.link import LinkConfig, PumpLink

__all__ = ['Fault', 'LinkConfig', 'PumpLink', 'State']
