"""The link: the only way between the ground station and the remote site.

One direction at a time is a :class:`DelayLine` (delay, jitter, loss, duplication, bandwidth) on a
:class:`Clock`; :class:`Endpoint` puts the protocol on top (versioned, authenticated messages, sequence
numbers, acknowledgements and retransmission); a carrier moves the bytes, in-process or over a socket.
"""
