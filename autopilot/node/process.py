"""``otter-autopilot``: the autopilot process, a thin shell around :class:`AutopilotNode`.

It owns the sockets, the wall clock and the command line; everything the boat decides is in
the node core. One UDP link to the plant (``--plant``, default ``udpout:127.0.0.1:4560``, the
PX4 simulator port) and one or more links to ground stations (``--gcs``, default
``udpout:127.0.0.1:14550``, where QGroundControl and MAVProxy listen; ``udpin:HOST:PORT`` for
ground stations that connect to us; repeat the option for several). With ``--sim SCENARIO``
the plant core runs in this process instead (:mod:`autopilot.node.internal_plant`, the
arrangement of ArduPilot's SITL) and only the ground-station links exist.

``--link-faults [LINK:]SPEC`` (LINK ``plant`` or ``gcs``, none for both) runs a link over a
simulated poor radio (:mod:`plant.link_faults`). ``--signing-key FILE`` or
``--signing-passphrase-file FILE`` turns on MAVLink 2 signing on the ground-station links
(:mod:`autopilot.node.signing`): what we send is signed, and what could change the boat's
state is accepted only signed with that key.

The plant learns our address from our first packet, so until it talks we send it a
HEARTBEAT once a second. Replies to a ground station go to the link where its system id was
heard; telemetry goes to every link; a ground station that connects to a ``udpin`` link gets a
HEARTBEAT at once, not at the next second of simulated time. SIGINT/SIGTERM stop cleanly
(sockets closed; parameters and plans are already on disk, written atomically when they
changed).
"""

from __future__ import annotations

import argparse
import math
import select
import signal
import struct
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.signing import (
    SigningKeyError,
    add_signing_options,
    load_signing_key,
    new_signing_state,
)
from autopilot.node.udp_link import LinkUrlError, UdpLink
from autopilot.vehicle.outgoing import Outgoing
from autopilot.vehicle.state_store import StateStore, StateStoreError, load_state
from plant.cpu_pinning import CpuPinningError, add_cpu_option, pin_to_cpu
from plant.link_faults import (
    LinkFaultsError,
    add_link_faults_option,
    faults_per_link,
    named_links,
)
from plant.numba_blas import provide_blas_modules
from plant.program_exit import exit_program
from plant.repeated_frames import RepeatedFrames

if TYPE_CHECKING:
    # The node, its vehicle and their compiled kernels are imported once the command line
    # is read (``--help`` and a bad option answer at once); the plant core only by --sim.
    from autopilot.node.internal_plant import InternalPlant
    from autopilot.node.node import AutopilotNode

#: Wall-clock period of the node's link timers [s].
TICK_S = 0.05
#: Longest wait in select() [s]; also the resolution of stop requests.
SELECT_TIMEOUT_S = 0.02
#: Wall time between our HEARTBEATs to the plant until it is heard and while its link is lost
#: [s]: a plant that binds its socket just after our first one was sent starts this soon after.
PLANT_HELLO_S = 0.2
#: Largest datagram of batched messages to a ground station [bytes]: one 1500-byte MTU less the
#: IPv4 and UDP headers, with room for IP options.
MAX_DATAGRAM_BYTES = 1400


class _Stop:
    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: object) -> None:
        self.requested = True


def _parse_param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--param {text!r}: expected NAME=VALUE")
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {text!r}: {value!r} is not a number") from None


def _parser() -> argparse.ArgumentParser:
    """The ``otter-autopilot`` command line."""
    parser = argparse.ArgumentParser(
        prog="otter-autopilot", description="Otter USV autopilot (MAVLink 2, HIL lockstep)."
    )
    parser.add_argument(
        "--plant", default=None, help="plant link URL (default udpout:127.0.0.1:4560)"
    )
    sim = parser.add_argument_group(
        "internal plant",
        "run the plant core in this process instead of linking to otter-plant (as ArduPilot's "
        "SITL --model does): the same flight, several times faster",
    )
    sim.add_argument("--sim", type=Path, default=None, metavar="SCENARIO", help="scenario TOML")
    sim.add_argument("--seed", type=int, default=None, help="override the scenario seed (>= 0)")
    sim.add_argument("--truth-log", type=Path, default=None, help="truth CSV, every step")
    sim.add_argument(
        "--obstacle-log",
        type=Path,
        default=None,
        help="obstacle CSV (t,index,north,east,radius), as otter-plant writes it",
    )
    sim.add_argument(
        "--speed", type=float, default=None, help="real-time factor X > 0 (default lockstep)"
    )
    parser.add_argument(
        "--gcs",
        action="append",
        default=None,
        help="ground-station link URL, repeatable (default udpout:127.0.0.1:14550)",
    )
    parser.add_argument("--state-dir", type=Path, default=None, help="persist params and plans")
    parser.add_argument(
        "--param",
        action="append",
        type=_parse_param,
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter at start (after the stored values), repeatable",
    )
    parser.add_argument(
        "--no-lockstep-pause",
        action="store_true",
        help="answer the plant while disarmed too (simulated time never stands still)",
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="exit after S seconds of wall time"
    )
    add_link_faults_option(parser, links=("plant", "gcs"))
    add_signing_options(parser)
    add_cpu_option(parser)
    return parser


def _parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The arguments, checked across options (``--sim`` and what needs it, ranges)."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        args.faults = faults_per_link(args.link_faults, ("plant", "gcs"))
    except LinkFaultsError as err:
        parser.error(str(err))
    if args.sim is None:
        for name in ("seed", "truth_log", "obstacle_log", "speed"):
            if getattr(args, name) is not None:
                parser.error(f"--{name.replace('_', '-')} needs --sim SCENARIO")
        args.plant = args.plant or "udpout:127.0.0.1:4560"
    elif args.plant is not None:
        parser.error("--plant and --sim exclude each other (--sim runs the plant here)")
    elif "plant" in named_links(args.link_faults):
        parser.error("--link-faults plant: --sim has no plant link (the plant runs here)")
    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0.0):
        parser.error(f"--speed: expected a real-time factor > 0, got {args.speed!r}")
    if args.seed is not None and args.seed < 0:
        parser.error(f"--seed: expected an integer >= 0, got {args.seed!r}")
    return args


class AutopilotProcess:
    """The event loop: sockets <-> node core."""

    def __init__(
        self,
        node: AutopilotNode,
        plant: UdpLink | None,
        gcs: list[UdpLink],
        internal: InternalPlant | None = None,
        store: StateStore | None = None,
    ) -> None:
        if (plant is None) == (internal is None):
            raise ValueError("exactly one of a plant link and an internal plant is needed")
        self.node = node
        self.plant = plant
        self.internal = internal
        self.gcs = gcs
        # one per ground-station link: a copy the radio repeated is dropped before the node
        self._repeated = [RepeatedFrames() for _ in gcs]
        self.store = store
        self._plant_heard = False
        self._last_tick = -1.0
        self._last_plant_hello = -10.0
        self.unsendable = 0

    @property
    def repeated_gcs_frames(self) -> int:
        """Copies of ground-station frames dropped (see :mod:`plant.repeated_frames`)."""
        return sum(repeated.repeats for repeated in self._repeated)

    def route(self, outgoing: list[Outgoing]) -> None:
        """Send node output: replies to the link that knows the target, the rest to all.

        Consecutive messages for the same destination leave in one datagram (MAVLink over UDP
        allows several packets per datagram, as ArduPilot sends them; pymavlink, MAVProxy,
        MAVSDK and QGroundControl parse them all): the 5 Hz streams fall due on the same step,
        and eight system calls and ground-station wake-ups become one. A datagram stays under
        ``MAX_DATAGRAM_BYTES`` so that it is not fragmented on an Ethernet or Wi-Fi link.

        What the node asked to keep is written first (``--state-dir``): an acknowledged
        upload or parameter is on disk before its acknowledgement leaves.
        """
        if self.store is not None:
            for event in self.node.drain_saves():
                self.store.carry_out(event)
        batch: list[list[bytes]] = []  # per message, its packet for each link of destination
        size = 0
        destination: tuple[int | None, list[UdpLink]] | None = None
        for item in outgoing:
            msg = item.message
            target = item.target[0] if item.target else None
            links = self.gcs
            if target:
                links = [link for link in self.gcs if link.knows_system(target)] or self.gcs
            if batch and destination != (target, links):
                self._send_batch(batch, *destination)
                batch, size = [], 0
            destination = (target, links)
            try:
                packed = [link.pack(msg) for link in links]
            except (struct.error, mavlink.MAVError) as err:
                # A message that does not encode is a bug to report, not a reason to leave the
                # boat without its autopilot.
                self.unsendable += 1
                if self.unsendable <= 10:
                    print(f"otter-autopilot: cannot send {msg.get_type()}: {err}", file=sys.stderr)
                continue
            if batch and size + len(packed[0]) > MAX_DATAGRAM_BYTES:
                self._send_batch(batch, *destination)
                batch, size = [], 0
            batch.append(packed)
            size += len(packed[0])
        if batch:
            self._send_batch(batch, *destination)

    @staticmethod
    def _send_batch(batch: list[list[bytes]], target: int | None, links: list[UdpLink]) -> None:
        for i, link in enumerate(links):
            link.send_bytes(b"".join(packed[i] for packed in batch), target_system=target)

    def _release(self) -> None:
        """The answer the node held back, to the plant once released (an arm came in)."""
        if self.internal is not None:
            self.internal.accept(self.node.release_commands())
            return
        answer = self.node.release_actuator()
        if answer is not None:
            self.plant.send(answer)

    def step_once(self, timeout_s: float = SELECT_TIMEOUT_S) -> None:
        """Wait for input once and handle everything that arrived."""
        now = time.monotonic()
        # The plant (udpin) learns our address from our first packet; a plant started again
        # (a restart) must hear us before it sends anything.
        unheard = not self._plant_heard or self.node.plant_link_lost
        if unheard and now - self._last_plant_hello >= PLANT_HELLO_S:
            self.plant.send(self.node.heartbeat())
            self._last_plant_hello = now
        readable, _, _ = select.select([self.plant, *self.gcs], [], [], timeout_s)
        if self.plant in readable or self.plant.faults_pending:
            # One datagram per wake-up: the plant sends one a step and waits, so a second read
            # would almost always be a failed system call (a resend is read on the next pass).
            for msg, _address in self.plant.receive(max_datagrams=1):
                self._plant_heard = True
                answer = self.node.handle_plant(msg)
                if answer is not None:
                    self.plant.send(answer)
            self.route(self.node.drain())
        self.serve_gcs(readable)

    def wait_gcs(self, timeout_s: float) -> list:
        """The ground-station links with input, waiting at most ``timeout_s`` [s] (wall)."""
        if not self.gcs:
            if timeout_s > 0.0:
                time.sleep(timeout_s)
            return []
        return select.select(self.gcs, [], [], timeout_s)[0]

    def serve_gcs(self, readable: list) -> None:
        """Handle what the ``readable`` ground-station links brought, and the link timers."""
        now = time.monotonic()
        for link, repeated in zip(self.gcs, self._repeated, strict=True):
            if link in readable or link.faults_pending:
                for msg, _address in link.receive():
                    if repeated.heard_before(msg, now):
                        continue
                    self.route(self.node.handle_gcs(msg, now))
                for address in link.take_new_peers():
                    link.send_bytes(link.pack(self.node.heartbeat()), address=address)
                self._release()
                self.route(self.node.drain())
        if self.gcs and self.gcs[0].signing is not None:
            # One signing state checks every ground-station link.
            self.node.signing_refused(self.gcs[0].signing.reject_count)
        if now - self._last_tick >= TICK_S:
            self._last_tick = now
            self.route(self.node.tick(now))
            self._release()
            self.route(self.node.drain())

    def close(self) -> None:
        """Close every socket (and write the internal plant's truth log)."""
        if self.internal is not None:
            self.internal.close()
        else:
            self.plant.close()
        for link in self.gcs:
            link.close()


def build_node(args: argparse.Namespace) -> tuple[AutopilotNode, StateStore | None]:
    """The node core from the command line (state directory and parameter overrides), and
    the state directory's store if there is one.

    Raises
    ------
    ParameterError, StateStoreError
        A bad --param or an unusable state directory.
    """
    from autopilot.node.node import AutopilotNode
    from autopilot.vehicle.configuration import VesselModel, default_parameter_table

    vessel = VesselModel.otter()
    table = default_parameter_table(vessel)
    store = None if args.state_dir is None else StateStore(args.state_dir)
    node = AutopilotNode(
        vessel,
        table,
        stored=None if store is None else load_state(store, table),
        pause_when_disarmed=not args.no_lockstep_pause,
    )
    if args.param:
        table = node.params.table
        table = table.update(dict(args.param))
        node.replace_parameters(table)
        node.system_id = int(table.get("SYSID_THISMAV"))
    return node, store


def _open_links(
    args: argparse.Namespace, node: AutopilotNode, key: bytes | None
) -> tuple[UdpLink | None, list[UdpLink], InternalPlant | None] | None:
    """The plant link (or the plant core inside, ``--sim``) and the ground-station links;
    None, said on stderr, when one cannot be opened."""
    sysid = node.system_id
    plant = internal = None
    gcs: list[UdpLink] = []
    try:
        streams = None if key is None else new_signing_state(key)
        for i, url in enumerate(args.gcs or ["udpout:127.0.0.1:14550"]):
            gcs.append(
                UdpLink(
                    url,
                    source_system=sysid,
                    source_component=1,
                    faults=args.faults.get("gcs"),
                    fault_stream=1 + i,
                    signing_key=key,
                    signing_link_id=i,
                    signing_streams=streams,
                )
            )
        if args.sim is None:
            plant = UdpLink(
                args.plant, source_system=sysid, source_component=1, faults=args.faults.get("plant")
            )
        else:
            # The ground stations hear the boat before the plant core (which loads its
            # compiled step when imported) and the kernels of its first step load, as they do
            # from an autopilot whose plant is still starting.
            for link in gcs:
                link.send_bytes(link.pack(node.heartbeat()))
            from autopilot.node.internal_plant import build_internal_plant
            from plant.scenario import ScenarioError

            try:
                internal = build_internal_plant(
                    args.sim, args.seed, node, args.truth_log, args.obstacle_log
                )
            except ScenarioError as err:
                print(f"otter-autopilot: {err}", file=sys.stderr)
                for link in gcs:
                    link.close()
                return None
    except (LinkUrlError, OSError) as err:
        print(f"otter-autopilot: {err}", file=sys.stderr)
        for link in gcs:
            link.close()
        if internal is not None:
            internal.close()
        return None
    return plant, gcs, internal


def main(argv: Sequence[str] | None = None) -> int:
    """Run the autopilot; 0 on a clean stop, 2 for bad arguments or state."""
    args = _parse_args(argv)
    try:
        pin_to_cpu(args.cpu)
    except CpuPinningError as err:
        print(f"otter-autopilot: {err}", file=sys.stderr)
        return 2
    provide_blas_modules()  # before the first kernel loads: see plant.numba_blas
    from autopilot.vehicle.parameters import ParameterError

    try:
        node, store = build_node(args)
    except (ParameterError, StateStoreError) as err:
        print(f"otter-autopilot: {err}", file=sys.stderr)
        return 2
    for text in node.notices:
        print(f"otter-autopilot: {text}", file=sys.stderr)
    try:
        key = load_signing_key(args.signing_key, args.signing_passphrase_file)
    except SigningKeyError as err:
        print(f"otter-autopilot: {err}", file=sys.stderr)
        return 2
    links = _open_links(args, node, key)
    if links is None:
        return 2
    plant, gcs, internal = links
    sysid = node.system_id
    process = AutopilotProcess(node, plant, gcs, internal, store)
    print(
        f"otter-autopilot: ready, system {sysid}; plant "
        f"{args.plant or f'inside (--sim {args.sim})'}; ground stations "
        f"{', '.join(args.gcs or ['udpout:127.0.0.1:14550'])}",
        file=sys.stderr,
        flush=True,
    )
    stop = _Stop()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    deadline = None if args.duration is None else time.monotonic() + args.duration

    def keep_going() -> bool:
        return not stop.requested and (deadline is None or time.monotonic() < deadline)

    try:
        if internal is None:
            process.step_once(0.0)  # the first HEARTBEATs leave before the kernels load
            while keep_going():
                process.step_once()
        else:
            from autopilot.node.internal_plant import run_internal

            run_internal(process, internal, speed=args.speed, keep_going=keep_going)
    finally:
        process.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _report(node, plant, gcs, internal, process.repeated_gcs_frames)
    return 0


def _report(
    node: AutopilotNode,
    plant: UdpLink | None,
    gcs: list[UdpLink],
    internal: InternalPlant | None,
    repeated_gcs_frames: int,
) -> None:
    """The closing diagnostics on stderr: where simulated time stopped, what was ignored."""
    c = node.counters
    nav = node.vehicle.nav
    print(
        f"otter-autopilot: stopped at t={node.time_usec / 1e6:.2f} s; {c.gnss_fixes} GNSS "
        f"fixes, first pause at {c.first_pause_usec} us, plant on its own clock from "
        f"{c.free_running_usec} us; ignored: {c.stale_sensor} stale, "
        f"{c.bad_sensor} bad sensor, {c.foreign} foreign plant messages, "
        f"{c.unsupported_commands} unsupported commands, {repeated_gcs_frames} repeated "
        f"ground-station frames, filter {nav.ignored_imu_count} IMU "
        f"/ {nav.ignored_gnss_count} GNSS samples; bad packets: "
        + ("" if plant is None else f"plant {plant.bad_packets}, ")
        + f"gcs {sum(link.bad_packets for link in gcs)}",
        file=sys.stderr,
    )
    if internal is not None:
        print(f"otter-autopilot: {internal.report()}", file=sys.stderr)


def run() -> NoReturn:
    """The ``otter-autopilot`` command: :func:`main`, its files closed, then out without the
    interpreter's teardown (:func:`plant.program_exit.exit_program`)."""
    exit_program(main())


if __name__ == "__main__":
    run()
