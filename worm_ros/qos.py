"""QoS profiles shared by every publisher and subscriber of the worm's topics (all reliable)."""
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _reliable(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


#: High-rate streams (state, actuator, pump status, gait, valve commands): the latest few.
STATE_QOS = _reliable(10)

#: Control-loop inputs: only the newest sample matters, so a slow callback never works
#: through a backlog of stale ones.
CONTROL_QOS = _reliable(1)

#: Per-cycle reports: few and precious, kept for late joiners such as a recorder.
REPORT_QOS = _reliable(1000, DurabilityPolicy.TRANSIENT_LOCAL)

#: A recorder's subscriptions: a deep queue, so bursts are not dropped.
RECORD_QOS = _reliable(1000)

#: Lockstep (``worm_bringup --lockstep``): each message of the loop is sent once, and a node
#: or recorder that matches a publisher late must still get every one of them, so publishers
#: keep their history for late joiners. Deep enough for the start of a run.
LOCKSTEP_HISTORY = 5000
LOCKSTEP_QOS = _reliable(LOCKSTEP_HISTORY, DurabilityPolicy.TRANSIENT_LOCAL)

#: A lockstep loop input: the newest message, also one sent before this subscription matched.
LOCKSTEP_CONTROL_QOS = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)


class LockstepEntities:
    """A node mixin for lockstep: publishers and subscriptions made without rclpy's default QoS
    event handlers (the incompatible-QoS and incompatible-type warnings, two per publisher and
    subscription).

    The executor builds its wait set anew for every wake and enters each of them, so they were
    most of the entities a lockstep step waits on, in each node, for warnings about a peer
    whose QoS or type does not match: in lockstep every stream's QoS is this module's. A node
    sets ``_lockstep_entities`` before it creates any; free-running nodes keep the warnings.
    """

    _lockstep_entities = False

    def create_publisher(self, *args, **kwargs):
        if self._lockstep_entities:
            kwargs.setdefault('event_callbacks',
                              PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

    def create_subscription(self, *args, **kwargs):
        if self._lockstep_entities:
            kwargs.setdefault('event_callbacks',
                              SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(*args, **kwargs)
