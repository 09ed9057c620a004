"""The campus's hosts as the console sees them: clocks off, campus files that differ.

From the console's own :class:`~edge_agent.net.wire.Decoder` (every accepted message's wall time,
every campus digest refused), text events for the campus dashboard when a host's state changes:
its clock goes beyond the threshold (or comes back), or it runs another campus file.
"""

from __future__ import annotations

from edge_agent.net.wire import Decoder


class HostHealth:
    def __init__(self, decoder: Decoder) -> None:
        self.decoder = decoder
        self._clock_flagged: set[str] = set()
        self._foreign: dict[str, str] = {}

    def events(self) -> list[str]:
        """What changed since the last call, as dashboard events."""
        clock, campus = self.decoder.clock, self.decoder.campus
        events = []
        flagged = clock.flagged()
        for sender in sorted(set(flagged) - self._clock_flagged):
            events.append(f"clock of {sender} off by {flagged[sender]:+.2f} s (beyond "
                          f"±{clock.warn_s:g} s: is NTP/chrony running on its host?)")
        for sender in sorted(self._clock_flagged - set(flagged)):
            events.append(f"clock of {sender} back within ±{clock.warn_s:g} s")
        self._clock_flagged = set(flagged)
        for sender, digest in sorted(campus.mismatched.items()):
            if self._foreign.get(sender) != digest:
                events.append(f"{sender} runs another campus file (digest {digest}, ours "
                              f"{campus.digest}): its messages are rejected")
        self._foreign = dict(campus.mismatched)
        return events
