"""A vehicle core and a ground-station core talking datagrams through a poor radio, in memory.

Every message is packed by its sender's pymavlink and parsed by the receiver's, one
datagram at a time (a frame a datagram cuts short goes with it, as over UDP), and crosses
the seeded channels of ``--link-faults`` (:mod:`plant.link_faults`), one each way, on a
virtual clock: the protocols of the UDP tests' lossy link, over hundreds of rounds in
seconds, the same on every run.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from plant.hil_wire import drop_partial_frame
from plant.link_faults import LinkFaults

#: The link of tests/gcs/test_lossy_transfers.py (``--link-faults gcs:...``).
LOSSY_RADIO = "loss=0.3,dup=0.1,reorder=0.1,delay_ms=10,corrupt=0.02,seed={seed}"

GCS = (255, 190)
VEHICLE = (1, 1)

#: A ground-station core's step: a received message (None for a tick) and the time [s] in,
#: the messages to send out.
Step = Callable[[mavlink.MAVLink_message | None, float], Iterable[mavlink.MAVLink_message]]


class LossyRadio:
    """The radio between one vehicle core and the ground-station operations run over it.

    Parameters
    ----------
    spec : str
        ``--link-faults`` text (see :data:`LOSSY_RADIO`).
    vehicle : object
        The vehicle's protocol core: ``handle(msg, now_s)`` and, if it has timers,
        ``tick(now_s)``, each returning Outgoing replies.
    dt_s : float
        Virtual clock step [s].
    """

    def __init__(self, spec: str, vehicle, dt_s: float = 0.002):
        faults = LinkFaults.parse(spec)
        self.up, self.down = faults.channel(0), faults.channel(1)
        self.vehicle = vehicle
        self._gcs_out = mavlink.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
        self._vehicle_out = mavlink.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
        self._vehicle_in, self._gcs_in = mavlink.MAVLink(None), mavlink.MAVLink(None)
        for parser in (self._vehicle_in, self._gcs_in):
            parser.robust_parsing = True  # a corrupted frame becomes BAD_DATA, not an error
        self.now_s, self.dt_s = 0.0, dt_s

    def operate(
        self,
        start: Iterable[mavlink.MAVLink_message],
        step: Step,
        finished: Callable[[], bool],
        duration_s: float = 60.0,
    ) -> None:
        """Send ``start``, then run the radio until ``finished()`` or ``duration_s`` [s]."""
        self._send(self.up, self._gcs_out, start)
        end = self.now_s + duration_s
        vehicle_tick = getattr(self.vehicle, "tick", None)
        while not finished() and self.now_s < end:
            self.now_s += self.dt_s
            now = self.now_s
            for data in self.up.due(now):
                for msg in self._parse(self._vehicle_in, data):
                    replies = self.vehicle.handle(msg, now)
                    self._send(self.down, self._vehicle_out, (o.message for o in replies))
            for data in self.down.due(now):
                for msg in self._parse(self._gcs_in, data):
                    self._send(self.up, self._gcs_out, step(msg, now))
            if vehicle_tick is not None:
                self._send(self.down, self._vehicle_out, (o.message for o in vehicle_tick(now)))
            self._send(self.up, self._gcs_out, step(None, now))

    @staticmethod
    def _parse(parser: mavlink.MAVLink, data: bytes) -> list[mavlink.MAVLink_message]:
        messages = [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        drop_partial_frame(parser)
        return messages

    def _send(self, channel, packer: mavlink.MAVLink, messages) -> None:
        for msg in messages:
            channel.push(msg.pack(packer), self.now_s)
            packer.seq = (packer.seq + 1) % 256  # as MAVLink.send numbers each frame
