"""Inputs taken in a batch on a node's own timer instead of one executor callback per message.

A node that reads a 1 kHz topic but acts once per control period (the observer) paid for each message with a
wake-up of its executor, the construction of a Python message and a callback: about 250 µs of CPU per joint state
in the real-time graph (bench/profile_graph.py --mode realtime). Here the subscriptions belong to a second node
that no executor spins: DDS queues their messages (keep-last, the QoS depth: enough for the longest gap between
two takes), and :meth:`Intake.take` takes them all (about 6 µs each, as bytes with ``raw``), then hands them to
their handlers in the order they were received (the middleware's reception stamps; one topic's messages keep their
order), so the node sees the same sequence as one callback each would have given it.

The intake node is named after its node with ``_intake``; its topics must be absolute (a ``~`` would expand to the
intake node's name).
"""
from __future__ import annotations

import time

import rclpy


def _never(_msg):  # the intake node is never spun: no callback runs
    raise AssertionError("an intake subscription's callback ran: its node must not be added to an executor")


class Intake:
    def __init__(self, node):
        self.node = rclpy.create_node(f"{node.get_name()}_intake", namespace=node.get_namespace(),
                                      context=node.context, start_parameter_services=False,
                                      enable_rosout=False)
        self._subs = []  # (subscription, handler)
        # the reception stamps are the system clock's (CLOCK_REALTIME); monotonic = realtime - offset
        self._offset_ns = time.time_ns() - time.monotonic_ns()

    def subscribe(self, msg_type, topic: str, handler, qos, raw: bool = False):
        """handler(message or bytes, received) — received in monotonic seconds (usv_arm_common.timing.now_s)."""
        if topic.startswith("~"):
            raise ValueError(f"intake topic '{topic}' must be absolute")
        sub = self.node.create_subscription(msg_type, topic, _never, qos, raw=raw)
        self._subs.append((sub, handler))
        return sub

    def take(self) -> int:
        """Take every queued message of every subscription and hand them over in reception order; the count."""
        items = []
        for i, (sub, _h) in enumerate(self._subs):
            h = sub.handle
            with h:
                while True:
                    r = h.take_message(sub.msg_type, sub.raw)
                    if r is None:
                        break
                    items.append((r[1]["received_timestamp"], i, r[0]))
        if len(self._subs) > 1:
            items.sort(key=lambda it: (it[0], it[1]))  # stable: a topic's own order is kept on equal stamps
        off = self._offset_ns
        for ts, i, msg in items:
            self._subs[i][1](msg, (ts - off) * 1e-9)
        return len(items)

    def destroy(self) -> None:
        self.node.destroy_node()
