"""``otter-gcs``: the ground-station command line.

``otter-gcs --connect URL [--target-system 1] SUBCOMMAND``, one operation per call, each a
thin shell around a pure core over :class:`gcs.connection.VehicleConnection`:

- ``upload FILE`` / ``download FILE``: mission protocol (``gcs.mission_client``); a
  ``.waypoints`` file carries the mission only, a ``.plan`` mission, fence and rally;
- ``clear [--type mission|fence|rally|all]``;
- ``param list | get NAME | set NAME VALUE`` (``gcs.parameter_client``);
- ``arm [--force]``, ``disarm``, ``mode NAME`` (DO_SET_MODE with ArduPilot Rover custom
  modes, see ``autopilot.vehicle.modes``), ``start`` (MAV_CMD_MISSION_START);
- ``watch [--duration S]`` (``gcs.watch``), ``log FILE.tlog [--duration S]``;
- ``run FILE`` (``gcs.run_mission``: upload, start, arm, until complete), ``plot TLOG``.

Failures print one line naming what went wrong (an unreachable vehicle, the vehicle's
MAV_MISSION_RESULT / MAV_RESULT in words, the file and line of a bad mission file, a
refused parameter with the value it kept) and exit with status 1, without a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: MAVLink 2 framing

from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.signing import SigningKeyError, add_signing_options, load_signing_key
from autopilot.vehicle.mission_items import (
    MAV_MISSION_TYPE_ALL,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_TYPE_RALLY,
    MissionItem,
    split_home,
)
from autopilot.vehicle.modes import UnknownModeError, mode_from_name
from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES
from gcs.connection import (
    FORCE_ARM_MAGIC,
    CommandRefusedError,
    LinkError,
    OperationTimeoutError,
    VehicleConnection,
    VehicleUnreachable,
)
from gcs.mission_client import DownloadDone, MissionClient, MissionTransferError
from gcs.mission_file import MissionFile, MissionFileError, read_mission_file, write_mission_file
from gcs.mission_timeout import TIMEOUT_HELP, mission_timeout_s
from gcs.montecarlo.cli import add_montecarlo_parsers, add_report_parser
from gcs.param_option import add_param_option
from gcs.parameter_client import Outcome, ParameterClient, ParameterClientError, ParamValue
from gcs.run_sequence import RunPlan, RunResult
from gcs.tlog import TlogError
from gcs.watch import VehicleStatus
from plant.link_faults import LinkFaults, LinkFaultsError, add_link_faults_option

__all__ = ["GcsError", "main"]

DEFAULT_URL = "udpin:127.0.0.1:14550"
#: Types named by ``clear --type`` and the MAV_MISSION_TYPE each means.
CLEAR_TYPES = {
    "mission": MAV_MISSION_TYPE_MISSION,
    "fence": MAV_MISSION_TYPE_FENCE,
    "rally": MAV_MISSION_TYPE_RALLY,
    "all": MAV_MISSION_TYPE_ALL,
}
_PLAN_TYPES = (
    ("mission", MAV_MISSION_TYPE_MISSION),
    ("fence", MAV_MISSION_TYPE_FENCE),
    ("rally", MAV_MISSION_TYPE_RALLY),
)
#: Refresh period of ``watch`` on a terminal / between plain lines [s of wall clock].
_WATCH_TTY_PERIOD_S = 0.1
_WATCH_LINE_PERIOD_S = 1.0


class GcsError(RuntimeError):
    """An operation that failed in a way the user must hear about (message says why)."""


# ---------------------------------------------------------------------------- operations
def _connect(args: argparse.Namespace, tlog_path: Path | None = None) -> VehicleConnection:
    link = VehicleConnection(
        args.connect,
        target_system=args.target_system,
        tlog_path=tlog_path,
        link_faults=args.faults,
        signing_key=args.key,
    )
    try:
        link.wait_heartbeat(args.connect_timeout)
    except VehicleUnreachable:
        link.close()
        raise
    return link


def _mission_client(link: VehicleConnection) -> MissionClient:
    return MissionClient(link.system_id, link.component_id, *link.target)


def upload_items(link: VehicleConnection, items: Sequence[MissionItem], mission_type: int) -> int:
    """Upload ``items`` as the vehicle's plan of ``mission_type``; the number stored.

    Raises
    ------
    MissionTransferError
        Refused (its message names the MAV_MISSION_RESULT) or no answer.
    """
    client = _mission_client(link)
    done = link.run_mission_operation(
        client, client.start_upload(items, mission_type, time.monotonic())
    )
    return done.count


def download_items(link: VehicleConnection, mission_type: int) -> tuple[MissionItem, ...]:
    """The vehicle's plan of ``mission_type``, in seq order.

    Raises
    ------
    MissionTransferError
        Refused or no answer.
    """
    client = _mission_client(link)
    done = link.run_mission_operation(client, client.start_download(mission_type, time.monotonic()))
    assert isinstance(done, DownloadDone)
    return done.items


def clear_items(link: VehicleConnection, mission_type: int) -> None:
    """Clear the vehicle's plan of ``mission_type`` (255: all three)."""
    client = _mission_client(link)
    link.run_mission_operation(client, client.start_clear(mission_type, time.monotonic()))


def list_parameters(link: VehicleConnection, client: ParameterClient) -> dict[str, ParamValue]:
    """Every parameter of the vehicle, by name in index order.

    Raises
    ------
    GcsError
        The list did not complete.
    """
    result = link.run_parameter_operation(client, client.start_list(time.monotonic()))
    if result.outcome is not Outcome.DONE:
        raise GcsError(f"parameter list: {result.outcome.value}: {result.reason}")
    return dict(result.values)


def _known_parameter(values: dict[str, ParamValue], name: str) -> ParamValue:
    name = name.upper()
    if name not in values:
        raise GcsError(
            f"{name}: no such parameter on the vehicle ({len(values)} parameters; "
            "see otter-gcs param list)"
        )
    return values[name]


def set_parameter(link: VehicleConnection, name: str, value: float) -> ParamValue:
    """Set ``name`` to ``value`` and return the vehicle's echo.

    Raises
    ------
    GcsError
        Unknown name, refused (``"WP_SPEED: vehicle refused 9.0, value stays 1.0"``), or no
        echo.
    """
    client = ParameterClient(target_system=link.target_system)
    values = list_parameters(link, client)
    old = _known_parameter(values, name)
    try:
        start = client.start_set(old.name, value, time.monotonic())
    except ParameterClientError as err:
        raise GcsError(str(err)) from err
    result = link.run_parameter_operation(client, start)
    if result.outcome is Outcome.DONE:
        assert result.value is not None
        return result.value
    if result.outcome is Outcome.REFUSED and result.value is not None:
        raise GcsError(
            f"{old.name}: vehicle refused {_show(value)}, value stays {_show(result.value.value)}"
        )
    raise GcsError(f"{old.name}: {result.outcome.value}: {result.reason}")


def _show(value: float) -> str:
    if isinstance(value, int):
        return str(value)
    return f"{value:.7g}" if not float(value).is_integer() else f"{float(value):.1f}"


def _home_for_plan(link: VehicleConnection) -> tuple[float, float, float] | None:
    """The vehicle's HOME_POSITION (lat, lon [deg], alt [m]) if it has one, for a .plan
    of a mission without a home item."""
    result = link.command(
        mavlink.MAV_CMD_REQUEST_MESSAGE, [mavlink.MAVLINK_MSG_ID_HOME_POSITION], timeout_s=1.0
    )
    if result != mavlink.MAV_RESULT_ACCEPTED:
        return None
    deadline = time.monotonic() + 1.0
    while (remaining := deadline - time.monotonic()) > 0:
        msg = link.recv(remaining)
        if msg is not None and msg.get_type() == "HOME_POSITION" and link.is_from_vehicle(msg):
            return (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
    return None


# ---------------------------------------------------------------------------- subcommands
def _cmd_upload(args: argparse.Namespace, out: TextIO) -> int:
    path = Path(args.file)
    contents = read_mission_file(path)  # before connecting: a bad file needs no vehicle
    with _connect(args) as link:
        types = _PLAN_TYPES if path.suffix.lower() == ".plan" else _PLAN_TYPES[:1]
        counts = []
        for label, mission_type in types:
            count = upload_items(link, getattr(contents, label), mission_type)
            counts.append(f"{count} {label}")
    print(f"uploaded {path}: {', '.join(counts)} items", file=out)
    return 0


def _cmd_download(args: argparse.Namespace, out: TextIO) -> int:
    path = Path(args.file)
    is_plan = path.suffix.lower() == ".plan"
    if not is_plan and path.suffix.lower() not in (".waypoints", ".txt"):
        raise MissionFileError(f"{path}: unknown mission file type {path.suffix!r}")
    with _connect(args) as link:
        plans = {
            label: download_items(link, mission_type)
            for label, mission_type in (_PLAN_TYPES if is_plan else _PLAN_TYPES[:1])
        }
        home = None
        if is_plan and split_home(plans["mission"])[0] is None and plans["mission"]:
            home = _home_for_plan(link)
    write_mission_file(path, MissionFile(**plans), planned_home=home)
    counts = ", ".join(f"{len(items)} {label}" for label, items in plans.items())
    print(f"downloaded {counts} items to {path}", file=out)
    return 0


def _cmd_clear(args: argparse.Namespace, out: TextIO) -> int:
    with _connect(args) as link:
        clear_items(link, CLEAR_TYPES[args.type])
    print(f"cleared {args.type}", file=out)
    return 0


def _cmd_param(args: argparse.Namespace, out: TextIO) -> int:
    with _connect(args) as link:
        if args.action == "list":
            values = list_parameters(link, ParameterClient(target_system=link.target_system))
            for value in values.values():
                print(f"{value.name:<16} {_show(value.value)}", file=out)
            return 0
        if args.action == "get":
            values = list_parameters(link, ParameterClient(target_system=link.target_system))
            value = _known_parameter(values, args.name)
            print(f"{value.name} = {_show(value.value)}", file=out)
            return 0
        value = set_parameter(link, args.name, args.value)
    print(f"{value.name} = {_show(value.value)}", file=out)
    return 0


def _cmd_arm(args: argparse.Namespace, out: TextIO) -> int:
    params = [1.0, FORCE_ARM_MAGIC if args.force else 0.0]
    with _connect(args) as link:
        link.command_accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, params)
    print("armed", file=out)
    return 0


def _cmd_disarm(args: argparse.Namespace, out: TextIO) -> int:
    with _connect(args) as link:
        link.command_accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0.0])
    print("disarmed", file=out)
    return 0


def _cmd_mode(args: argparse.Namespace, out: TextIO) -> int:
    mode = mode_from_name(args.name)
    with _connect(args) as link:
        link.command_accepted(
            mavlink.MAV_CMD_DO_SET_MODE,
            [float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mode.value)],
        )
    print(f"mode {mode.name}", file=out)
    return 0


def _cmd_start(args: argparse.Namespace, out: TextIO) -> int:
    with _connect(args) as link:
        link.command_accepted(mavlink.MAV_CMD_MISSION_START, [0.0, 0.0])
    print("mission started", file=out)
    return 0


def _deadline(duration_s: float | None) -> float:
    return math.inf if duration_s is None else time.monotonic() + duration_s


def _cmd_watch(args: argparse.Namespace, out: TextIO) -> int:
    tty = out.isatty()
    period = _WATCH_TTY_PERIOD_S if tty else _WATCH_LINE_PERIOD_S
    status = VehicleStatus(target_system=args.target_system)
    with _connect(args) as link:
        end = _deadline(args.duration)
        next_print = time.monotonic()
        changed = status.update(link.last_heartbeat)
        while (now := time.monotonic()) < end:
            msg = link.recv(min(next_print, end) - now)
            if msg is not None:
                changed = status.update(msg) or changed
            if changed and time.monotonic() >= next_print:
                line = status.line()
                if tty:
                    out.write("\r" + line + "\x1b[K")
                else:
                    out.write(line + "\n")
                out.flush()
                changed = False
                next_print = time.monotonic() + period
    if tty:
        out.write("\n")
    return 0


def _cmd_log(args: argparse.Namespace, out: TextIO) -> int:
    path = Path(args.file)
    with _connect(args, tlog_path=path) as link:
        end = _deadline(args.duration)
        while (now := time.monotonic()) < end:
            link.recv(min(end - now, 1.0))
        received = link.received
    print(f"logged {received} messages to {path}", file=out)
    return 0


def _cmd_run(args: argparse.Namespace, out: TextIO) -> int:
    from gcs.run_mission import run_mission_udp

    path = Path(args.file)
    contents = read_mission_file(path)
    if not contents.mission:
        raise MissionFileError(f"{path}: no mission items to fly")
    parameters = dict(args.param)
    if args.controller is not None:
        parameters["CRS_CTRL"] = float(COURSE_CONTROLLER_VALUES[args.controller])
    timeout_s = args.timeout
    if timeout_s is None:
        timeout_s = mission_timeout_s(contents.mission, parameters)
        print(f"mission time limit {timeout_s:g} s (from the mission)", file=out, flush=True)
    plan = RunPlan(
        contents.mission,
        contents.fence,
        contents.rally,
        parameters=parameters,
        timeout_s=timeout_s,
    )
    result = run_mission_udp(
        args.connect,
        plan,
        tlog_path=None if args.tlog is None else Path(args.tlog),
        status=lambda text: print(text, file=out, flush=True),
        connect_timeout_s=args.connect_timeout,
        target_system=args.target_system,
        link_faults=args.faults,
        signing_key=args.key,
    )
    _print_result(result, out)
    if not result.completed:
        raise GcsError(f"mission not completed: {result.reason}")
    return 0


def _print_result(result: RunResult, out: TextIO) -> None:
    reached = ", ".join(str(seq) for seq in result.reached) or "none"
    print(f"waypoints reached: {reached}", file=out)
    if result.t_start_s is not None:
        print(f"armed at t={result.t_start_s:.2f} s", file=out)
    if result.t_complete_s is not None:
        print(f"complete at t={result.t_complete_s:.2f} s", file=out)
        if result.t_start_s is not None:
            print(f"mission time {result.t_complete_s - result.t_start_s:.2f} s", file=out)
    print(f"result: {result.reason}", file=out)


def _cmd_plot(args: argparse.Namespace, out: TextIO) -> int:
    from gcs.plot import PlotInputError, plot_tlog  # matplotlib only when plotting

    tlog = Path(args.tlog)
    out_dir = Path(args.out) if args.out is not None else tlog.with_name(tlog.stem + "_plots")
    try:
        files = plot_tlog(tlog, out_dir)
    except PlotInputError as err:
        raise GcsError(str(err)) from err
    for file in files:
        print(file, file=out)
    return 0


# ---------------------------------------------------------------------------- parser
def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The ``otter-gcs`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="otter-gcs", description="Ground station for the Otter USV autopilot (MAVLink 2)."
    )
    parser.add_argument(
        "--connect",
        default=DEFAULT_URL,
        metavar="URL",
        help=f"vehicle link: udpin:HOST:PORT or udpout:HOST:PORT (default {DEFAULT_URL})",
    )
    parser.add_argument("--target-system", type=int, default=1, help="vehicle system id (1)")
    parser.add_argument(
        "--connect-timeout",
        type=_positive,
        default=5.0,
        metavar="S",
        help="wait this long for the vehicle's HEARTBEAT [s] (5)",
    )
    add_link_faults_option(parser, links=())
    add_signing_options(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")

    p = sub.add_parser("upload", help="upload a .waypoints or .plan file")
    p.add_argument("file")
    p.set_defaults(handler=_cmd_upload)
    p = sub.add_parser("download", help="download the plans to a .waypoints or .plan file")
    p.add_argument("file")
    p.set_defaults(handler=_cmd_download)
    p = sub.add_parser("clear", help="clear mission, fence, rally or all")
    p.add_argument("--type", choices=sorted(CLEAR_TYPES), default="mission")
    p.set_defaults(handler=_cmd_clear)

    p = sub.add_parser("param", help="list, get or set parameters")
    actions = p.add_subparsers(dest="action", required=True)
    actions.add_parser("list")
    a = actions.add_parser("get")
    a.add_argument("name")
    a = actions.add_parser("set")
    a.add_argument("name")
    a.add_argument("value", type=float)
    p.set_defaults(handler=_cmd_param)

    p = sub.add_parser("arm", help="arm the propellers")
    p.add_argument("--force", action="store_true", help="skip the pre-arm checks")
    p.set_defaults(handler=_cmd_arm)
    p = sub.add_parser("disarm", help="disarm")
    p.set_defaults(handler=_cmd_disarm)
    p = sub.add_parser("mode", help="MANUAL, HOLD, LOITER, DOCK, AUTO, RTL or GUIDED")
    p.add_argument("name")
    p.set_defaults(handler=_cmd_mode)
    p = sub.add_parser("start", help="MAV_CMD_MISSION_START")
    p.set_defaults(handler=_cmd_start)

    p = sub.add_parser("watch", help="live status line")
    p.add_argument("--duration", type=_positive, default=None, metavar="S")
    p.set_defaults(handler=_cmd_watch)
    p = sub.add_parser("log", help="log every message to a .tlog")
    p.add_argument("file", metavar="FILE.tlog")
    p.add_argument("--duration", type=_positive, default=None, metavar="S")
    p.set_defaults(handler=_cmd_log)

    p = sub.add_parser("run", help="upload, start, arm and fly a mission until complete")
    p.add_argument("file")
    p.add_argument(
        "--timeout",
        type=_positive,
        default=None,
        metavar="S",
        help=f"mission time limit [s of simulated time from arming]; {TIMEOUT_HELP}",
    )
    p.add_argument("--controller", choices=sorted(COURSE_CONTROLLER_VALUES), default=None)
    add_param_option(p, "set a parameter before the start, repeatable")
    p.add_argument("--tlog", default=None, metavar="FILE", help="log the run to this .tlog")
    p.set_defaults(handler=_cmd_run)

    p = sub.add_parser("plot", help="PNG figures of a logged run")
    p.add_argument("tlog")
    p.add_argument("--out", default=None, metavar="DIR", help="folder (default TLOG_plots)")
    p.set_defaults(handler=_cmd_plot)
    # Offline commands on a results database (no vehicle link): thesis 5.3.
    add_montecarlo_parsers(sub)
    add_report_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``otter-gcs`` subcommand; 0 on success, 1 on a failure (message on stderr),
    2 for bad arguments (argparse)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is not None:  # montecarlo / report
        return args.func(args)
    try:
        args.faults = LinkFaults.parse(args.link_faults[-1]) if args.link_faults else None
        args.key = load_signing_key(args.signing_key, args.signing_passphrase_file)
    except (LinkFaultsError, SigningKeyError) as err:
        parser.error(str(err))
    try:
        return args.handler(args, sys.stdout)
    except (
        VehicleUnreachable,
        LinkError,
        MissionTransferError,
        MissionFileError,
        CommandRefusedError,
        OperationTimeoutError,
        ParameterClientError,
        UnknownModeError,
        TlogError,
        FileNotFoundError,
        GcsError,
    ) as err:
        print(f"otter-gcs: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
