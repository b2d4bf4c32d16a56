"""One mission run in one process: plant core, autopilot node, ground-station sequence.

The three programs' cores, wired by an in-memory MAVLink link: message objects instead of
UDP datagrams, nothing of the autopilot bypassed (the node's HIL handling, mission and
parameter protocols, navigation filter, guidance and controllers all run). This is what the
Monte-Carlo runs, far faster than the three processes over UDP, and it gives
the same summary for the same seed (``tests/sitl/test_sitl_runs.py`` checks it against
``otter-sitl``):

- the plant's sensors reach the node as the fields of its HIL messages, built by
  ``plant.hil`` with their floats rounded to float32 as the wire does
  (:class:`autopilot.node.internal_plant.InternalPlant`); the node rounds its actuator
  commands the same way;
- messages from the ground station to the vehicle are packed and parsed
  (``gcs.mavlink_wire.as_received``), exactly what the UDP path delivers; they are few;
- messages from the vehicle to the ground station only get a header (the ground station
  reads them, the flight does not depend on them);
- the link clock is simulated time plus 1 ms for every exchange while the simulation is
  paused, so protocol timers behave as they would on a fast link;
- with ``link_faults`` both directions between ground station and vehicle are packed into
  datagrams, passed through the seeded faulty channels of :mod:`plant.link_faults` on the
  link clock and parsed back (what ``--link-faults gcs:...`` does over UDP); delayed and
  reordered datagrams are delivered as the link clock reaches them.

The ``Sitl`` API's internal plant (:class:`gcs.sitl_links.MemoryLink`) takes the same wire
(:class:`MemoryWire`) and the same exchange while paused (:func:`exchange_while_paused`); it
differs in when it stops (on the step a test's condition turns true).
"""

from __future__ import annotations

import copy
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.internal_plant import InternalPlant
from autopilot.node.node import COMPONENT_ID, AutopilotNode
from autopilot.vehicle.configuration import VesselModel
from gcs.mavlink_wire import as_received, with_header
from gcs.run_sequence import GCS_COMPONENT_ID, GCS_SYSTEM_ID, RunPlan, RunSequence
from plant.link_faults import LinkFaults
from plant.scenario import Scenario

#: Exchanges allowed while the simulation is paused before the run is declared stuck.
MAX_PAUSED_EXCHANGES = 200_000
#: Link-clock advance of one exchange while the simulation is paused [s]: the link clock is
#: simulated time plus this for every such exchange (the in-memory links' protocol timers).
PAUSE_TICK_S = 1e-3


class InProcessError(RuntimeError):
    """The in-process run could not go on (the ground station and vehicle stopped talking)."""


@dataclass
class InProcessRun:
    """Outcome of :func:`run_in_process`.

    Attributes
    ----------
    sequence : RunSequence
        The ground station's sequence, with its ``result``.
    truth : ndarray, shape (N, 17)
        True state every step (TRUTH_COLUMNS order), t = 0 first.
    impacts : ndarray, shape (N,) or None
        The plant's ``impact_mps`` of every row (speed into the quay when a contact began
        [m/s]); None in a scenario without a dock.
    wall_s : float
        Wall time of the run [s].
    node : AutopilotNode
        The autopilot core at the end (for inspection in tests).
    obstacles : ndarray, shape (M, 5)
        Where the obstacles really were: the rows ``otter-plant --obstacle-log`` writes
        (:data:`plant.obstacles.OBSTACLE_COLUMNS`) for the same states.
    """

    sequence: RunSequence
    truth: np.ndarray
    wall_s: float
    node: AutopilotNode
    obstacles: np.ndarray
    impacts: np.ndarray | None = None


class MemoryWire:
    """Both directions of an in-memory link between the node and a ground station: the
    vehicle's messages get a header, the ground station's are packed and parsed
    (``gcs.mavlink_wire``), and every exchange runs until both sides are quiet.

    Parameters
    ----------
    node : AutopilotNode
        The vehicle.
    station : callable (message, link time [s]) -> list of messages
        The ground station: what it sends on a message from the vehicle.
    log : list, optional
        Where every message either way goes as (link time [us], message), the vehicle's
        unpacked (a tlog is written from it).
    """

    #: Nothing arrives later than it was sent: steps without an event may be run through.
    quiet = True

    def __init__(
        self,
        node: AutopilotNode,
        station: Callable[[mavlink.MAVLink_message, float], list],
        log: list[tuple[int, mavlink.MAVLink_message]] | None = None,
    ) -> None:
        self._node = node
        self._station = station
        self._log = log
        self._vehicle_id = (node.system_id, COMPONENT_ID)

    def to_gcs(self, outgoing: list, link_t: float) -> None:
        """Vehicle output (the node's ``Outgoing`` items) to the ground station, its answers
        back, until both are quiet."""
        station, vehicle_id, log = self._station, self._vehicle_id, self._log
        while outgoing:
            replies: list = []
            for item in outgoing:
                msg = with_header(item.message, *vehicle_id)
                if log is not None:
                    log.append((round(link_t * 1e6), msg))
                replies += station(msg, link_t)
            outgoing = []
            for msg in replies:
                outgoing += self._received(msg, link_t)

    def to_vehicle(self, messages: Iterable[mavlink.MAVLink_message], link_t: float) -> None:
        """Ground-station messages to the vehicle, and what follows from them."""
        outgoing: list = []
        for msg in messages:
            outgoing += self._received(msg, link_t)
        self.to_gcs(outgoing, link_t)

    def _received(self, msg: mavlink.MAVLink_message, link_t: float) -> list:
        """A ground-station message as the node receives it; the node's output."""
        received = as_received(msg, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        if self._log is not None:
            self._log.append((round(link_t * 1e6), received))
        return self._node.handle_gcs(received, link_t)


class _FaultyChannel:
    """One direction of the in-memory link through a faulty channel: pack, fault, parse."""

    def __init__(self, faults: LinkFaults, stream: int, sender: tuple[int, int]) -> None:
        self._channel = faults.channel(stream)
        self._packer = mavlink.MAVLink(None, srcSystem=sender[0], srcComponent=sender[1])
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True  # corrupt datagrams come back as BAD_DATA

    def send(self, msg: mavlink.MAVLink_message, link_t: float) -> None:
        self._channel.push(bytes(copy.copy(msg).pack(self._packer)), link_t)

    def due(self, link_t: float) -> list[mavlink.MAVLink_message]:
        out = []
        for data in self._channel.due(link_t):
            out += [m for m in self._parser.parse_buffer(data) or () if m.get_type() != "BAD_DATA"]
        return out


class _FaultyWire:
    """Both directions through seeded faulty channels (vehicle to ground station: stream 0,
    back: stream 1): datagrams delayed and reordered are delivered as the link clock
    reaches them, so every step looks at the link."""

    quiet = False

    def __init__(self, node: AutopilotNode, sequence: RunSequence, faults: LinkFaults) -> None:
        self._node = node
        self._sequence = sequence
        self._down = _FaultyChannel(faults, 0, (node.system_id, COMPONENT_ID))
        self._up = _FaultyChannel(faults, 1, (GCS_SYSTEM_ID, GCS_COMPONENT_ID))

    def _pump(self, link_t: float) -> None:
        """Deliver what both channels have due, and the answers, until both are quiet."""
        down, up = self._down, self._up
        while True:
            to_station, to_node = down.due(link_t), up.due(link_t)
            if not to_station and not to_node:
                return
            for msg in to_station:
                for reply in self._sequence.handle(msg, link_t):
                    up.send(reply, link_t)
            for msg in to_node:
                for item in self._node.handle_gcs(msg, link_t):
                    down.send(item.message, link_t)

    def to_gcs(self, outgoing: list, link_t: float) -> None:
        """Vehicle output into the channel; what is due delivered."""
        for item in outgoing:
            self._down.send(item.message, link_t)
        self._pump(link_t)

    def to_vehicle(self, messages: list, link_t: float) -> None:
        """Ground-station messages into the channel; what is due delivered."""
        for msg in messages:
            self._up.send(msg, link_t)
        self._pump(link_t)


def run_in_process(
    scenario: Scenario,
    plan: RunPlan,
    *,
    seed: int | None = None,
    vessel: VesselModel | None = None,
    max_sim_s: float | None = None,
    link_faults: LinkFaults | None = None,
) -> InProcessRun:
    """Fly ``plan`` in ``scenario`` with the plant, the autopilot and the ground station in
    this process.

    Parameters
    ----------
    scenario : Scenario
        The world (its seed unless ``seed`` is given).
    plan : RunPlan
        Mission, parameters (e.g. CRS_CTRL) and streams, as for ``otter-gcs run``.
    seed : int, optional
        Overrides the scenario seed.
    vessel : VesselModel, optional
        The autopilot's design model (default: the thesis' Otter).
    max_sim_s : float, optional
        Hard stop [s of simulated time]; default: plan.timeout_s + 60 s.
    link_faults : LinkFaults, optional
        Run the ground-station link through seeded faulty channels (vehicle to ground
        station: stream 0, back: stream 1) on the link clock.

    Raises
    ------
    InProcessError
        If the simulation stays paused without the ground station making progress.
    """
    wall0 = time.perf_counter()
    node = AutopilotNode(vessel, pause_when_disarmed=True)
    # the plant's first sensors reach the node here; no truth file, the rows kept in memory
    internal = InternalPlant(scenario, node, None, seed=seed, keep_truth=True)
    sequence = RunSequence(plan)
    if link_faults is None or link_faults.is_clean:
        wire: MemoryWire | _FaultyWire = MemoryWire(node, sequence.handle)
    else:
        wire = _FaultyWire(node, sequence, link_faults)
    limit_s = (plan.timeout_s + 60.0) if max_sim_s is None else max_sim_s
    _fly(internal, sequence, wire, round(limit_s * 1e6))
    truth = np.array(internal.truth_rows)
    return InProcessRun(
        sequence,
        truth,
        time.perf_counter() - wall0,
        node,
        internal.sim.world.track(truth[:, 0]),
        np.array(internal.impacts) if scenario.dock is not None else None,
    )


def _fly(
    internal: InternalPlant,
    sequence: RunSequence,
    wire: MemoryWire | _FaultyWire,
    limit_usec: int,
) -> None:
    """Step the plant until the sequence has finished, the simulation stays paused, or
    simulated time reaches ``limit_usec`` [us]; the ground station is served between steps
    on the link clock (simulated time plus PAUSE_TICK_S for every exchange while paused)."""
    node, plant = internal.node, internal.sim
    quiet = wire.quiet
    pause_offset = 0.0
    while not sequence.finished:
        link_t = plant.time_s + pause_offset
        wire.to_gcs(node.drain(), link_t)  # also delivers what a faulty link delayed
        wire.to_vehicle(sequence.tick(link_t), link_t)
        pause_offset = _serve_while_paused(internal, sequence, wire, pause_offset)
        if sequence.finished or not internal.answer_due:
            break
        if plant.time_usec >= limit_usec:
            sequence.result.reason = sequence.result.reason or "simulation time limit"
            break
        internal.step_lockstep()  # the step, then its sensors to the node
        # Steps without an event for the ground station: nothing from the vehicle, no timer of
        # the sequence, the answer given. The exchanges above would find nothing to do.
        while (
            quiet
            and sequence.waiting
            and internal.answer_due
            and not node.has_output
            and plant.time_usec < limit_usec
        ):
            internal.step_quietly(limit_usec)


def _serve_while_paused(
    internal: InternalPlant,
    sequence: RunSequence,
    wire: MemoryWire | _FaultyWire,
    pause_offset: float,
) -> float:
    """Exchanges with the ground station while the node withholds its answer (the lockstep
    pause), each advancing the link clock by PAUSE_TICK_S, until the node answers or the
    sequence has finished; the pause offset after them [s].

    Raises
    ------
    InProcessError
        Still paused after MAX_PAUSED_EXCHANGES exchanges.
    """
    plant = internal.sim
    paused = 0
    while not internal.answer_due and not sequence.finished:
        paused += 1
        if paused > MAX_PAUSED_EXCHANGES:
            raise InProcessError(
                f"simulation paused at t={plant.time_s:.2f} s and the ground station is "
                f"stuck in phase {sequence.phase.value}"
            )
        pause_offset += PAUSE_TICK_S
        exchange_while_paused(internal, wire, sequence.tick, plant.time_s + pause_offset)
    return pause_offset


def exchange_while_paused(
    internal: InternalPlant,
    wire: MemoryWire | _FaultyWire,
    station_tick: Callable[[float], list],
    link_t: float,
) -> None:
    """One exchange with the ground station while the node withholds its answer (the
    lockstep pause), at link time ``link_t`` [s]: the node's timers, the ground station's,
    then the node's answer if it now gives one (an arm came in), and what it said.

    Parameters
    ----------
    internal : InternalPlant
        The plant and its node.
    wire : MemoryWire or _FaultyWire
        The link to the ground station.
    station_tick : callable (link time [s]) -> list of messages
        The ground station's timer.
    link_t : float
        The link clock [s]: simulated time plus PAUSE_TICK_S for every exchange while
        paused.
    """
    node = internal.node
    wire.to_gcs(node.tick(link_t), link_t)
    wire.to_vehicle(station_tick(link_t), link_t)
    internal.accept(node.release_commands())
    wire.to_gcs(node.drain(), link_t)
