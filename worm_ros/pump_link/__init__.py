"""Host side of the pump-driver link (docs/protocol.md), no ROS: the codec (``codec``), the
protocol session without I/O (``session``), the transport that owns the port (``link``) and the
process that runs it apart from its owner's GIL (``process``)."""
from worm_ros.pump_link.codec import BoardFault, State, Verb
from worm_ros.pump_link.link import LinkConfig, PumpLink
from worm_ros.pump_link.session import LinkSession, Phase

__all__ = ['BoardFault', 'LinkConfig', 'LinkSession', 'Phase', 'PumpLink', 'State', 'Verb']
