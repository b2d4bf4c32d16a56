"""Fly one mission over a real MAVLink link: :class:`gcs.run_sequence.RunSequence` on UDP.

The shell of ``otter-gcs run`` and of ``otter-sitl run`` (docs/design.md, "The ground station"):
the sequence core decides every message (connect, parameters, streams, upload, MISSION_START,
arm, run until MISSION_CURRENT says COMPLETE, disarm); this module only connects, keeps our
HEARTBEAT going at 1 Hz, ticks the core every ~20 ms of wall clock and logs every message to
the ``.tlog``. The in-process Monte-Carlo (``gcs.inprocess``) runs the same core without
sockets, so both paths send the vehicle the same messages in the same order.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs.connection import OperationTimeoutError, VehicleConnection, describe_command_result
from gcs.run_sequence import (
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    Phase,
    RunPlan,
    RunResult,
    RunSequence,
)
from plant.link_faults import LinkFaults

__all__ = ["open_vehicle_link", "run_mission_on", "run_mission_udp"]

#: Wait for the first HEARTBEAT before the run is given up [s of wall clock].
CONNECT_TIMEOUT_S = 10.0
#: Silence of the vehicle after which the link counts as lost [s of wall clock]: 5 missed
#: heartbeats (heartbeat service) plus margin; simulated time cannot tell, it stops too.
LINK_TIMEOUT_S = 10.0


def run_mission_udp(
    url: str,
    plan: RunPlan,
    *,
    tlog_path: Path | None = None,
    wall_timeout_s: float = 3600.0,
    status: Callable[[str], None] | None = None,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    link_timeout_s: float = LINK_TIMEOUT_S,
    target_system: int = 1,
    link_faults: LinkFaults | None = None,
    signing_key: bytes | None = None,
) -> RunResult:
    """Fly ``plan`` on the vehicle at ``url`` and return how it went.

    Parameters
    ----------
    url : str
        pymavlink connection string of the vehicle, e.g. ``udpin:127.0.0.1:14550``.
    plan : RunPlan
        Mission (fence, rally), parameters, streams and the mission timeout [s of simulated
        time, from arming].
    tlog_path : pathlib.Path, optional
        Log every message received and sent here (pymavlink ``.tlog``).
    wall_timeout_s : float
        Hard limit of the whole run [s of wall clock], > 0. When it passes the vehicle is
        sent a disarm and the result says why.
    status : callable (str) -> None, optional
        Told of every phase change and reached waypoint (``"phase upload"``,
        ``"reached 3"``), e.g. ``print``.
    connect_timeout_s : float
        Wait for the vehicle's first HEARTBEAT [s of wall clock].
    link_timeout_s : float
        End the run (not completed, reason "link lost") when nothing came from the vehicle
        for this long [s of wall clock], e.g. the autopilot process died.
    target_system : int
        The vehicle's system id.
    link_faults : LinkFaults, optional
        Simulate a poor radio under the ground station's connection.
    signing_key : bytes, optional
        MAVLink 2 signing key (32 bytes).

    Returns
    -------
    RunResult
        ``completed`` only when the vehicle reported the mission COMPLETE; ``reason``,
        reached items and the simulated start/completion times.

    Raises
    ------
    gcs.connection.VehicleUnreachable
        No HEARTBEAT within ``connect_timeout_s``.
    gcs.connection.LinkError
        ``url`` cannot be opened or the tlog cannot be created.
    """
    with open_vehicle_link(
        url,
        tlog_path=tlog_path,
        target_system=target_system,
        link_faults=link_faults,
        signing_key=signing_key,
    ) as link:
        return run_mission_on(
            link,
            plan,
            wall_timeout_s=wall_timeout_s,
            status=status,
            connect_timeout_s=connect_timeout_s,
            link_timeout_s=link_timeout_s,
        )


def open_vehicle_link(
    url: str,
    *,
    tlog_path: Path | None = None,
    target_system: int = 1,
    link_faults: LinkFaults | None = None,
    signing_key: bytes | None = None,
) -> VehicleConnection:
    """The ground station's link to the vehicle at ``url`` as :func:`run_mission_udp` opens
    it (our identity, tlog, faults, signing; the arguments as there). A ``udpin`` link is
    bound once this returns, so it may be opened before the vehicle starts: its first
    HEARTBEAT then waits in the socket instead of being lost.

    Raises
    ------
    gcs.connection.LinkError
        ``url`` cannot be opened or the tlog cannot be created.
    """
    return VehicleConnection(
        url,
        system_id=GCS_SYSTEM_ID,
        component_id=GCS_COMPONENT_ID,
        target_system=target_system,
        tlog_path=tlog_path,
        link_faults=link_faults,
        signing_key=signing_key,
    )


def run_mission_on(
    link: VehicleConnection,
    plan: RunPlan,
    *,
    wall_timeout_s: float = 3600.0,
    status: Callable[[str], None] | None = None,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    link_timeout_s: float = LINK_TIMEOUT_S,
) -> RunResult:
    """:func:`run_mission_udp` on a link already open (:func:`open_vehicle_link`); the
    arguments and the result as there. The link stays open.

    Raises
    ------
    gcs.connection.VehicleUnreachable
        No HEARTBEAT within ``connect_timeout_s``.
    """
    if not wall_timeout_s > 0:
        raise ValueError(f"wall_timeout_s: expected > 0 s, got {wall_timeout_s!r}")
    target_system = link.target_system
    sequence = RunSequence(plan, target_system=target_system)
    tell = status if status is not None else (lambda _text: None)
    heartbeat = link.wait_heartbeat(connect_timeout_s)
    shown = {"phase": sequence.phase, "reached": 0}

    def report() -> None:
        if sequence.phase is not shown["phase"]:
            shown["phase"] = sequence.phase
            tell(f"phase {sequence.phase.value}")
        reached = sequence.result.reached
        for seq in reached[shown["reached"] :]:
            tell(f"reached {seq} at t={sequence.sim_time_s:.1f} s")
        shown["reached"] = len(reached)

    last_heard = [time.monotonic()]
    lost: list[str] = []

    def step(msg: object, now_s: float) -> list:
        if msg is None:
            silent_s = now_s - last_heard[0]
            if silent_s > link_timeout_s:
                lost.append(
                    f"link lost: nothing from system {target_system} for {silent_s:.1f} s "
                    f"in phase {sequence.phase.value}"
                )
                return []
            out = sequence.tick(now_s)
        else:
            if link.is_from_vehicle(msg):
                last_heard[0] = now_s
            out = sequence.handle(msg, now_s)
        report()
        return out

    link.send_all(sequence.start(time.monotonic()))
    link.send_all(step(heartbeat, time.monotonic()))
    try:
        link.drive(
            step,
            lambda: sequence.finished or bool(lost),
            wall_timeout_s,
            what="mission run",
        )
        if lost:
            sequence.result.completed = False
            sequence.result.reason = lost[0]
    except OperationTimeoutError:
        result = sequence.result
        result.completed = False
        result.reason = (
            f"wall-clock timeout after {wall_timeout_s:g} s in phase {sequence.phase.value}"
        )
        if sequence.phase in (Phase.ARM, Phase.RUNNING, Phase.DISARM):
            result.reason += _disarm(link)
        return result
    return sequence.result


def _disarm(link: VehicleConnection) -> str:
    """Disarm after a failed run; what happened, to append to the run's reason (the run
    already failed: a disarm without an answer must not hide that with another error)."""
    try:
        result = link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0.0], timeout_s=0.5, retries=2)
    except OperationTimeoutError as err:
        return f"; disarm not acknowledged ({err})"
    if result != mavlink.MAV_RESULT_ACCEPTED:
        return f"; disarm refused ({describe_command_result(result)})"
    return "; disarmed"
