"""UDP MAVLink links of the autopilot shell, with more than one peer per link.

pymavlink's ``udpin`` connection answers only the last address it heard from, so two ground
stations on one port would steal each other's replies. This link keeps every peer heard within
``peer_timeout_s`` (wall clock), parses each peer's byte stream with its own decoder (a corrupt
datagram from one peer cannot desynchronise another), sends telemetry to all peers and a reply
to the peer where its target system was last heard.

The lockstep messages (HIL_SENSOR, HIL_GPS, ATTITUDE in, HIL_ACTUATOR_CONTROLS out) go through
:mod:`plant.hil_wire`, byte-for-byte pymavlink's encoding at a fraction of its cost; everything
else through pymavlink. Every packet sent takes the link's next sequence number (0..255).

URLs follow pymavlink: ``udpin:HOST:PORT`` (bind and wait for peers) and ``udpout:HOST:PORT``
(send to a fixed address; replies come back to our ephemeral port).

Optional layers: ``faults`` (:mod:`plant.link_faults`) passes every datagram sent and
received through a seeded faulty channel, as a poor radio would; ``signing_key`` signs every
packet sent (MAVLink 2 signing, :mod:`autopilot.node.signing`) and refuses incoming packets
that are unsigned (but for the read-only requests), wrongly signed or replayed, counting them
in ``signing.reject_count``.
"""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.signing import new_signing_state, signing_timestamp
from plant.hil_wire import HilDecoder, encode
from plant.link_faults import LinkFaults

Address = tuple[str, int]


class LinkUrlError(ValueError):
    """A link URL that is not ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``."""


@dataclass(frozen=True)
class LinkUrl:
    """A parsed ``udpin:``/``udpout:`` URL."""

    listen: bool
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> LinkUrl:
        """Parse ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``."""
        scheme, _, rest = url.partition(":")
        host, _, port_text = rest.rpartition(":")
        if scheme not in ("udpin", "udpout") or not host or not port_text.isdigit():
            raise LinkUrlError(
                f"link URL {url!r} is not understood; expected udpin:HOST:PORT or udpout:HOST:PORT"
            )
        port = int(port_text)
        if not 0 <= port <= 65535:
            raise LinkUrlError(f"link URL {url!r}: port {port} is outside 0..65535")
        return cls(listen=scheme == "udpin", host=host, port=port)


@dataclass
class _Peer:
    parser: HilDecoder
    last_heard_s: float
    systems: set[int] = field(default_factory=set)


class UdpLink:
    """One UDP socket speaking MAVLink 2 to one or more peers.

    Parameters
    ----------
    url : str
        ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``.
    source_system, source_component : int
        Our MAVLink identity for outgoing packets.
    peer_timeout_s : float
        A listening link forgets a peer not heard for this long [s, wall clock].
    faults : LinkFaults, optional
        Pass datagrams through a faulty channel each way (streams ``2 * fault_stream`` out,
        ``2 * fault_stream + 1`` in).
    fault_stream : int
        Which link of the program this is (seeds the fault draws), >= 0.
    signing_key : bytes, optional
        32-byte MAVLink 2 secret key: sign what we send, check what we receive.
    signing_link_id : int
        Our link id in the signatures, 0..255.
    signing_streams : pymavlink MAVLinkSigning, optional
        The incoming signing state to share with other links (the replay check remembers
        each stream's last timestamp there, whichever link or peer a packet arrives on);
        default: one of this link's own.
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int,
        source_component: int,
        peer_timeout_s: float = 10.0,
        faults: LinkFaults | None = None,
        fault_stream: int = 0,
        signing_key: bytes | None = None,
        signing_link_id: int = 0,
        signing_streams: mavlink.MAVLinkSigning | None = None,
    ) -> None:
        self.url = LinkUrl.parse(url)
        self.peer_timeout_s = peer_timeout_s
        self._packer = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._seq = 0
        self._faults_out = self._faults_in = None
        if faults is not None and not faults.is_clean:
            self._faults_out = faults.channel(2 * fault_stream)
            self._faults_in = faults.channel(2 * fault_stream + 1)
        self._sign = None
        self.signing: mavlink.MAVLinkSigning | None = None
        if signing_key is not None:
            self._sign = new_signing_state(signing_key, link_id=signing_link_id)
            self.signing = signing_streams or new_signing_state(signing_key)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._peers: dict[Address, _Peer] = {}
        #: Peers a listening link heard for the first time, until :meth:`take_new_peers`.
        self._new_peers: list[Address] = []
        self._fixed: Address | None = None
        if self.url.listen:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.bind((self.url.host, self.url.port))
        else:
            self._fixed = (socket.gethostbyname(self.url.host), self.url.port)
            self._sock.bind(("0.0.0.0", 0))
            self._peers[self._fixed] = self._new_peer()
        self._sock.setblocking(False)
        self.bad_packets = 0
        self.sent_packets = 0

    def _new_peer(self) -> _Peer:
        return _Peer(parser=HilDecoder(signing=self.signing), last_heard_s=time.monotonic())

    def fileno(self) -> int:
        """The socket's file descriptor, for ``select``."""
        return self._sock.fileno()

    @property
    def local_address(self) -> Address:
        """The bound (host, port)."""
        return self._sock.getsockname()

    def set_source_system(self, system_id: int) -> None:
        """Change our MAVLink system id (the SYSID_THISMAV parameter)."""
        self._packer.srcSystem = system_id

    def receive(self, max_datagrams: int = 256) -> list[tuple[mavlink.MAVLink_message, Address]]:
        """Read every waiting datagram and return the messages parsed from them."""
        out: list[tuple[mavlink.MAVLink_message, Address]] = []
        now = time.monotonic()
        faults = self._faults_in
        if faults is not None:
            self._flush_outbound(now)
            for data, address in faults.due_tagged(now):
                self._accept(data, address, now, out)
        for _ in range(max_datagrams):
            try:
                data, address = self._sock.recvfrom(65535)
            except BlockingIOError:
                break
            except ConnectionRefusedError:
                # ICMP port unreachable from a udpout peer that is not up yet.
                continue
            if faults is None:
                self._accept(data, address, now, out)
            else:
                for late, late_address in faults.transmit_tagged(data, now, address):
                    self._accept(late, late_address, now, out)
        if self.url.listen:
            for address in [
                a for a, p in self._peers.items() if now - p.last_heard_s > self.peer_timeout_s
            ]:
                del self._peers[address]
        return out

    def take_new_peers(self) -> list[Address]:
        """The peers heard for the first time since the last call (listening links only)."""
        new, self._new_peers = self._new_peers, []
        return [address for address in new if address in self._peers]

    @property
    def faults_pending(self) -> bool:
        """True if the fault layer holds datagrams back (call :meth:`receive` to move them)."""
        return bool(
            (self._faults_in is not None and self._faults_in.next_due_s is not None)
            or (self._faults_out is not None and self._faults_out.next_due_s is not None)
        )

    def _accept(
        self,
        data: bytes,
        address: Address,
        now: float,
        out: list[tuple[mavlink.MAVLink_message, Address]],
    ) -> None:
        """Parse one datagram from ``address`` into ``out``."""
        peer = self._peers.get(address)
        if peer is None:
            if not self.url.listen:
                self.bad_packets += 1  # a stranger writing to our ephemeral port
                return
            peer = self._peers[address] = self._new_peer()
            self._new_peers.append(address)
        peer.last_heard_s = now
        decoder = peer.parser
        try:
            messages = decoder.decode(data)
        except mavlink.MAVError:
            self.bad_packets += 1
            return
        if decoder.bad_crc:
            self.bad_packets += decoder.bad_crc
            decoder.bad_crc = 0
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                # Refused signatures are counted in signing.reject_count instead.
                if getattr(msg, "reason", "") != "Invalid signature":
                    self.bad_packets += 1
                continue
            peer.systems.add(msg.get_srcSystem())
            out.append((msg, address))

    def knows_system(self, system_id: int) -> bool:
        """True if a peer of this link has sent messages as ``system_id``."""
        return any(system_id in peer.systems for peer in self._peers.values())

    def pack(self, msg: mavlink.MAVLink_message) -> bytes:
        """Encode a message with our identity and this link's next sequence number
        (``plant.hil_wire.encode``: pymavlink's bytes at a quarter of its cost)."""
        packer = self._packer
        sign = self._sign
        if sign is not None:
            # Timestamps follow the wall clock (a receiver refuses a new stream that starts
            # more than a minute behind its own), and never go back.
            sign.timestamp = max(sign.timestamp, signing_timestamp())
        data = encode(
            msg,
            seq=self._seq,
            system_id=packer.srcSystem,
            component_id=packer.srcComponent,
            signing=sign,
        )
        self._seq = (self._seq + 1) & 0xFF
        return data

    def send(self, msg: mavlink.MAVLink_message, *, target_system: int | None = None) -> None:
        """Send to the peer where ``target_system`` was heard, or to every peer."""
        data = self.pack(msg)
        self.send_bytes(data, target_system=target_system)

    def send_bytes(
        self,
        data: bytes,
        *,
        target_system: int | None = None,
        address: Address | None = None,
    ) -> None:
        """Send an encoded packet (see :meth:`send`); to ``address`` alone if given."""
        addresses = list(self._peers) if address is None else [address]
        if target_system:
            matching = [a for a, p in self._peers.items() if target_system in p.systems]
            if matching:
                addresses = matching
        faults = self._faults_out
        if faults is None:
            for address in addresses:
                self._sendto(data, address)
            return
        now = time.monotonic()
        for address in addresses:
            faults.push(data, now, address)
        self._flush_outbound(now)

    def _flush_outbound(self, now: float) -> None:
        for data, address in self._faults_out.due_tagged(now):
            self._sendto(data, address)

    def _sendto(self, data: bytes, address: Address) -> None:
        try:
            self._sock.sendto(data, address)
            self.sent_packets += 1
        except (ConnectionRefusedError, BlockingIOError):
            # Nobody listening yet (udpout before the GCS starts) or a full buffer: UDP
            # telemetry is best effort; protocols above retry.
            pass

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()
