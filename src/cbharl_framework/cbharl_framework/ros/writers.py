"""Telling from a topic's messages whether two live publishers write it (two graphs in one ROS domain).

The graph API cannot tell: a SIGKILLed publisher stays on the graph until its
participant's lease runs out (20 s with Fast DDS, measured), so a respawned node
would look doubled. The messages can: each publisher numbers its messages 1, 2, 3,
... (``publication_sequence_number`` of the message info rclpy passes a callback
of two arguments), and a subscriber receives one publisher's messages in order. A
publisher that replaces a dead one starts again from 1; two live ones interleave,
so a message continues the numbers of a publisher other than the newest.

:class:`WriterWatch` assigns each message to the publisher whose last number it
continues best (the largest number below it; the newest publisher on a tie) and
reports a second live publisher when a message continues an older one.

Pure Python.
"""

from __future__ import annotations

_REMEMBERED = 16  # publishers whose numbers are kept (the oldest are dead ones, or misassigned)

#: What a node says when it sees another live publisher on a topic it owns.
ADVICE = "two graphs share this ROS domain: give each launcher its own --namespace, or its own ROS_DOMAIN_ID"


class WriterWatch:
    """The publishers of one topic as seen in the sequence numbers of its messages."""

    def __init__(self) -> None:
        self._last: list[int] = []  # per publisher seen, oldest first: its last sequence number

    def note(self, info) -> bool:
        """Note a message's info (a dict with ``publication_sequence_number``); True if two publishers are live."""
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        if seq is None:
            return False  # this middleware does not number its messages
        below = [i for i, last in enumerate(self._last) if last < seq]
        if not below:
            self._last = [*self._last[-_REMEMBERED + 1 :], seq]  # a new publisher (or the first)
            return False
        best = max(below, key=lambda i: (self._last[i], i))
        self._last[best] = seq
        return best != len(self._last) - 1
