"""Whether a node in another process has discovered this one, so its service replies arrive.

A client sees a service as ready once *its* process has discovered the server. The server's
process discovers the client's reply reader on its own schedule, and a reply sent before that
is dropped (rmw_fastrtps waits only briefly for the match), so the request is
served and its answer never comes. A goal sent to a just-started gait manager, or a lifecycle
transition sent to the valve controller, is exposed to that. (A test's goal that once waited
its whole 30 s for an acceptance was another race, in rclpy's ActionClient: see
``tests/ros/harness.py``, ``on_probe``.)

``PeerHandshake`` asks the peer for no parameters, an idempotent request, and asks again each
``RETRY_S`` until an answer comes. An answer means that the peer has matched the reply reader of
this handshake, and so every reader this node made before it: discovery data from one process
arrives in the order it was made. Make the handshake after the clients it vouches for.
"""
from __future__ import annotations

import time

from rcl_interfaces.srv import GetParameters
from rclpy.node import Node


class PeerHandshake:
    """A predicate, polled while the caller spins: True once ``peer`` has answered."""

    RETRY_S = 1.0  # s between requests; a lost answer is not waited out any longer than this

    def __init__(self, node: Node, peer: str) -> None:
        """``peer``: the peer node's name, resolved in ``node``'s namespace."""
        self._client = node.create_client(GetParameters, f'{peer}/get_parameters')
        self._pending = None
        self._sent_at = 0.0
        self._answered = False
        self.requests = 0  # sent so far; more than one means an answer was lost or late

    def __call__(self) -> bool:
        if self._answered:
            return True
        if self._pending is not None and self._pending.done():
            self._answered = True
            return True
        now = time.monotonic()
        if self._client.service_is_ready() and (
                self._pending is None or now - self._sent_at > self.RETRY_S):
            if self._pending is not None:
                self._client.remove_pending_request(self._pending)
            self._pending = self._client.call_async(GetParameters.Request(names=[]))
            self._sent_at = now
            self.requests += 1
        return False

    @property
    def service_name(self) -> str:
        return self._client.srv_name
