"""Link status codes: the one enum of the radio, the link models and the ``links`` wire message.

``LinkStatus`` is defined here (the core may not import the runtime) and re-exported as
``vgai_world.core.radio.LinkStatus`` and ``vgai_world.runtime.protocol.LinkStatus``; ``LinkCode``
is the same enum under the link models' name. Codes 0-4 are the original radio's, with their value
and meaning unchanged, so a ``links`` message that uses no link model is byte-identical; 5-8
came with the link models (issue 15).

``status[i, j]`` is the fate, decided at relay step t, of the message sender j sent at t-1
towards receiver i. When several causes apply, the first one in this order is reported:
NO_LINK, SENDER_DOWN, SILENT, RECEIVER_DOWN, COLLIDED, LOST, (the Radio's OVER_BUDGET),
IN_FLIGHT, DELIVERED.
"""

from __future__ import annotations

from enum import IntEnum


class LinkStatus(IntEnum):
    """What happened at relay step t to j's message of t-1 towards i (the codes of the ``links``
    wire message, docs/RUNTIME.md)."""

    NO_LINK = 0
    """j is not a neighbour of i in the graph at t, beyond the radio's range cut-off, or i == j."""
    DELIVERED = 1
    """In i's inbox at t (one-step latency)."""
    LOST = 2
    """Dropped by the channel: the i.i.d. ``--loss`` model or the path-loss model's PER draw."""
    OVER_BUDGET = 3
    """i's per-step byte budget was full (applied by the Radio, not by the link models)."""
    SILENT = 4
    """The link was up but j sent nothing at t-1 (t = 0, a late or dead agent process)."""
    COLLIDED = 5
    """Another sender in i's hearing range (or i itself, half duplex) used j's ALOHA slot."""
    IN_FLIGHT = 6
    """Got through the channel, but its delay is d > 1 steps: it reaches i at (t-1) + d."""
    SENDER_DOWN = 7
    """j's radio is off at t-1 by the failure schedule (dropout, radio silence)."""
    RECEIVER_DOWN = 8
    """i's radio is off by the failure schedule (dropout, radio silence), so it heard nothing."""


LinkCode = LinkStatus
"""The link models' name for ``LinkStatus`` (one enum)."""

GOT_THROUGH = (LinkCode.DELIVERED, LinkCode.IN_FLIGHT)
"""Fates whose message reaches i, now or later."""
