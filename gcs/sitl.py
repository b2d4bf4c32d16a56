"""``otter-sitl``: one mission in software-in-the-loop, the three programs over real UDP.

``otter-sitl run MISSION --scenario SCENARIO --controller pid|pidsmc|stc --out DIR`` starts
``otter-plant`` and ``otter-autopilot`` as subprocesses on free UDP ports of 127.0.0.1, runs
the ground station's mission sequence (``gcs.run_mission.run_mission_udp``: set the course
controller, upload, MISSION_START, arm, log until complete or timeout, disarm), stops both
and writes into DIR:

- ``run.tlog``: every MAVLink message the ground station received;
- ``truth.csv``: the plant's true state every step, up to the mission's completion
  (:mod:`gcs.log_end`: the same seed gives the same file);
- ``obstacles.csv``: where the obstacles really were (:mod:`plant.obstacles`), as long;
- ``summary.json``: see :data:`gcs.summary.SUMMARY_KEYS` (errors from the true state);
- the plots of :func:`gcs.plot.plot_run` (unless ``--no-plots``);
- ``plant.log``, ``autopilot.log``: the two programs' stderr.

Exit status 0 only when the mission completed. Lockstep by default (as fast as the CPU
allows, deterministic: the same seed gives the same summary); ``--speed X`` runs the plant
at X times real time, for watching with QGroundControl attached (``--gcs`` adds a link).
The programs it starts get SIGTERM when it dies, even by SIGKILL (Linux), so none is left
flying on its own.

``--plant internal`` runs the plant core inside ``otter-autopilot --sim`` instead of as its own
process (no ``plant.log``; the autopilot writes ``truth.csv``): ArduPilot's SITL arrangement,
physics in the autopilot binary and MAVLink to the ground stations only. The flight is the
same, bit for bit; only the HIL round trip over UDP, which bounds the speed of the three
programs, is gone (``benchmarks/`` has the figures).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from autopilot.node.signing import SigningKeyError, add_signing_options, load_signing_key
from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES
from gcs.lockstep_cpu import claim_lockstep_cpu
from gcs.mission_file import MissionFile, MissionFileError, read_mission_file
from gcs.mission_timeout import TIMEOUT_HELP, mission_timeout_s
from gcs.param_option import add_param_option
from gcs.parent_death import die_with_parent
from plant.link_faults import (
    LinkFaultsError,
    add_link_faults_option,
    faults_per_link,
    named_links,
)
from plant.program_exit import exit_program

# The scenario, the metrics and the ground-station driver (numba's kernels among them) are
# imported by the functions that use them: ``otter-sitl`` starts its programs first and loads
# them while the autopilot starts, on the other core.
if TYPE_CHECKING:
    import numpy as np

    from gcs.run_sequence import RunPlan, RunResult
    from plant.scenario import Scenario

#: Wall-clock grace for a subprocess to stop after SIGTERM [s].
STOP_GRACE_S = 5.0
#: Longest wall-clock wait for the autopilot to be ready [s] (a first run compiles its kernels).
READY_TIMEOUT_S = 300.0
#: Wall time between arming attempts while the vehicle's navigation waits for the plant's
#: first sensors [s]: the plant process may still be loading its kernels when the autopilot is
#: ready. Simulated time stands still until the boat is armed, so this costs only wall time.
ARM_RETRY_S = 0.05
#: Where the plant runs: its own process over UDP, or inside the autopilot (``--sim``).
PLANT_MODES = ("udp", "internal")


class SitlError(RuntimeError):
    """The SITL run could not be carried out (a program failed to start, bad input)."""


def free_udp_port() -> int:
    """A UDP port of 127.0.0.1 that nobody is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def stop_program(process: subprocess.Popen) -> int:
    """SIGTERM, wait, SIGKILL if needed; returns the exit status."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=STOP_GRACE_S)
    return process.returncode


def program_commands(
    scenario: str | os.PathLike[str],
    *,
    seed: int | None,
    plant_port: int,
    gcs_port: int,
    truth_path: Path,
    obstacle_path: Path | None = None,
    plant: str = "udp",
    speed: float | None = None,
    extra_gcs: Sequence[str] = (),
    autopilot_args: Sequence[str] = (),
    plant_control_port: int | None = None,
    cpu: int | None = None,
) -> list[tuple[list[str], str]]:
    """The command lines of the SITL programs and their log names, in start order.

    ``plant="udp"``: ``otter-plant`` listening on ``plant_port``, then ``otter-autopilot``
    sending to it; ``"internal"``: ``otter-autopilot --sim`` alone. The autopilot sends to the
    ground station on ``gcs_port`` of 127.0.0.1 (and to every ``extra_gcs`` URL), with
    ``autopilot_args`` (link faults, signing) added to its command line. The plant
    writes its true state to ``truth_path`` and, if given, its obstacles to ``obstacle_path``;
    with ``plant_control_port`` it opens its control link there (:mod:`plant.sim_control`).
    With ``cpu`` (``plant="udp"``) both programs run on that CPU only: they take turns in
    lockstep (:mod:`plant.cpu_pinning`, :mod:`gcs.lockstep_cpu`).
    """
    plant_cmd = [
        sys.executable, "-m", "plant.process",
        "--listen", f"udpin:127.0.0.1:{plant_port}",
        "--scenario", str(scenario),
        "--truth-log", str(truth_path),
    ]  # fmt: skip
    if seed is not None:
        plant_cmd += ["--seed", str(seed)]
    if obstacle_path is not None:
        plant_cmd += ["--obstacle-log", str(obstacle_path)]
    if speed is not None:
        plant_cmd += ["--speed", str(speed)]
    autopilot_cmd = [
        sys.executable, "-m", "autopilot.node.process",
        "--gcs", f"udpout:127.0.0.1:{gcs_port}",
    ]  # fmt: skip
    if plant == "udp":
        autopilot_cmd += ["--plant", f"udpout:127.0.0.1:{plant_port}"]
    else:
        # The plant process's options, given to the autopilot that runs the plant core.
        autopilot_cmd += plant_cmd[plant_cmd.index("--scenario") :]
        autopilot_cmd[autopilot_cmd.index("--scenario")] = "--sim"
    for url in extra_gcs:
        autopilot_cmd += ["--gcs", url]
    autopilot_cmd += autopilot_args
    programs = [(autopilot_cmd, "autopilot.log")]
    if plant == "udp":
        if cpu is not None:
            autopilot_cmd += ["--cpu", str(cpu)]
            plant_cmd += ["--cpu", str(cpu)]
        if plant_control_port is not None:
            plant_cmd += ["--control", f"udpin:127.0.0.1:{plant_control_port}"]
        programs.insert(0, (plant_cmd, "plant.log"))
    return programs


def _wait_ready(autopilot: subprocess.Popen, log_path: Path) -> None:
    """Wait for the autopilot's "ready" line: the first run after an install compiles its
    kernels first, far longer than a ground station waits for a HEARTBEAT.

    Raises
    ------
    SitlError
        The autopilot exited first (its log's end in the message), or was not ready within
        ``READY_TIMEOUT_S``.
    """
    deadline = time.monotonic() + READY_TIMEOUT_S
    while "otter-autopilot: ready" not in log_path.read_text(errors="replace"):
        if autopilot.poll() is not None:
            tail = log_path.read_text(errors="replace")[-1500:]
            raise SitlError(f"otter-autopilot exited with {autopilot.returncode}:\n{tail}")
        if time.monotonic() > deadline:
            raise SitlError(f"otter-autopilot not ready within {READY_TIMEOUT_S:g} s")
        time.sleep(0.02)


def truth_rows(path: Path) -> np.ndarray:
    """The truth CSV as an (N, 17) array in TRUTH_COLUMNS order (exact floats)."""
    from gcs.metrics import load_truth

    return load_truth(path).rows()


def run_sitl(
    mission_path: str | os.PathLike[str],
    scenario: str | os.PathLike[str],
    controller: str,
    out_dir: str | os.PathLike[str],
    *,
    seed: int | None = None,
    speed: float | None = None,
    timeout_s: float | None = None,
    extra_gcs: Sequence[str] = (),
    params: dict[str, float] | None = None,
    quiet: bool = False,
    plant: str = "udp",
    plots: bool = True,
    link_faults: Sequence[str] = (),
    signing_key_file: Path | None = None,
    signing_passphrase_file: Path | None = None,
) -> dict[str, object]:
    """Fly one mission in SITL over UDP; returns the summary (also written to summary.json).

    Parameters
    ----------
    mission_path : path
        ``.waypoints`` or ``.plan`` file.
    scenario : path
        Scenario TOML.
    controller : str
        "pid", "pidsmc" or "stc".
    out_dir : path
        Output folder (created).
    seed : int, optional
        Overrides the scenario seed.
    speed : float, optional
        Real-time factor for the plant; None = lockstep.
    timeout_s : float, optional
        Longest mission [s of simulated time from arming]; default from the mission and the
        scenario (:func:`gcs.mission_timeout.mission_timeout_s`).
    extra_gcs : sequence of str
        More ground-station links for the autopilot (e.g. ``udpout:127.0.0.1:14550`` for QGC).
    params : dict, optional
        Further parameters to set before the start.
    plant : str
        "udp": ``otter-plant`` as its own process, HIL over UDP (docs/design.md's three programs);
        "internal": the plant core inside ``otter-autopilot --sim`` (ArduPilot's SITL
        arrangement; the same flight, faster: no HIL round trip over UDP).
    plots : bool
        Write the PNG figures (``otter-gcs plot DIR/run.tlog`` draws them from the log at any
        time).
    link_faults : sequence of str
        ``--link-faults`` specs, ``[LINK:]SPEC`` with LINK ``plant`` (the HIL link) or
        ``gcs`` (the autopilot's link to this ground station; its faults act in the
        autopilot, on both directions); given to ``otter-autopilot``.
    signing_key_file, signing_passphrase_file : path, optional
        MAVLink 2 signing for the autopilot and this ground station
        (:func:`autopilot.node.signing.load_signing_key`).

    Raises
    ------
    SitlError
        Bad controller, file or scenario, or a program that would not start.
    """
    mission = _checked_mission(mission_path, controller, seed, plant)
    autopilot_args, key = _link_options(
        link_faults, plant, signing_key_file, signing_passphrase_file
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plant_port, gcs_port = free_udp_port(), free_udp_port()
    truth_path, tlog_path = out / "truth.csv", out / "run.tlog"
    obstacles_path = out / "obstacles.csv"
    parameters = {"CRS_CTRL": float(COURSE_CONTROLLER_VALUES[controller]), **(params or {})}
    with ExitStack() as logs:
        lockstep = logs.enter_context(claim_lockstep_cpu()) if plant == "udp" else None
        programs = program_commands(
            scenario,
            seed=seed,
            plant_port=plant_port,
            gcs_port=gcs_port,
            truth_path=truth_path,
            obstacle_path=obstacles_path,
            plant=plant,
            speed=speed,
            extra_gcs=extra_gcs,
            autopilot_args=autopilot_args,
            cpu=None if lockstep is None else lockstep.cpu,
        )

        def start(cmd: list[str], log_name: str) -> subprocess.Popen:
            log = logs.enter_context(open(out / log_name, "w"))
            return subprocess.Popen(
                cmd, stdout=log, stderr=subprocess.STDOUT, preexec_fn=die_with_parent
            )

        processes: list[subprocess.Popen] = []
        try:
            # The plant first (it listens), then the autopilot; stopped in the other order.
            for cmd, log_name in programs:
                processes.insert(0, start(cmd, log_name))
            # While the programs start: the scenario (the programs read the same file and
            # stop on the same error) and the ground-station driver.
            from gcs.run_mission import open_vehicle_link, run_mission_on

            scen, plan = _scenario_and_plan(scenario, seed, mission, parameters, timeout_s)
            # Bound before the autopilot is ready: its first HEARTBEAT waits in the socket
            # rather than being lost, which would cost the run a heartbeat period.
            link = logs.enter_context(
                open_vehicle_link(
                    f"udpin:127.0.0.1:{gcs_port}", tlog_path=tlog_path, signing_key=key
                )
            )
            _wait_ready(processes[0], out / "autopilot.log")
            wall0 = time.perf_counter()
            status = None if quiet else (lambda text: print(f"otter-sitl: {text}", file=sys.stderr))
            result = run_mission_on(link, plan, status=status)
            wall = result.link_duration_s() or (time.perf_counter() - wall0)
        finally:
            for process in processes:  # the autopilot first: the plant waits for it
                stop_program(process)
    return _write_outputs(
        out, Path(mission_path).name, mission, scen, controller, result, wall, plots=plots
    )


def _checked_mission(
    mission_path: str | os.PathLike[str], controller: str, seed: int | None, plant: str
) -> MissionFile:
    """The mission file to fly, once the controller, seed and plant mode are known good
    (:func:`run_sitl`'s arguments).

    Raises
    ------
    SitlError
        A bad controller, an unreadable mission or one without items, a negative seed, an
        unknown plant mode.
    """
    if controller not in COURSE_CONTROLLER_VALUES:
        raise SitlError(
            f"controller {controller!r}: expected one of {', '.join(COURSE_CONTROLLER_VALUES)}"
        )
    try:
        mission = read_mission_file(mission_path)
    except (MissionFileError, OSError) as err:
        raise SitlError(str(err)) from err
    if not mission.mission:
        raise SitlError(f"{mission_path}: no mission items to fly")
    if seed is not None and seed < 0:
        raise SitlError(f"seed {seed!r}: expected an integer >= 0")
    if plant not in PLANT_MODES:
        raise SitlError(f"plant {plant!r}: expected one of {', '.join(PLANT_MODES)}")
    return mission


def _link_options(
    link_faults: Sequence[str],
    plant: str,
    signing_key_file: Path | None,
    signing_passphrase_file: Path | None,
) -> tuple[list[str], bytes | None]:
    """The autopilot's options for its links' faults and signing, and the signing key of
    this ground station (None: unsigned); :func:`run_sitl`'s arguments.

    Raises
    ------
    SitlError
        A bad fault spec, an unreadable key, or plant faults without a plant link.
    """
    try:
        faults_per_link(list(link_faults), ("plant", "gcs"))  # a bad spec fails here
        key = load_signing_key(signing_key_file, signing_passphrase_file)
    except (LinkFaultsError, SigningKeyError) as err:
        raise SitlError(str(err)) from err
    if plant == "internal" and "plant" in named_links(list(link_faults)):
        raise SitlError("--link-faults plant: --plant internal has no plant link")
    autopilot_args = [f"--link-faults={spec}" for spec in link_faults]
    if signing_key_file is not None:
        autopilot_args += ["--signing-key", str(signing_key_file)]
    if signing_passphrase_file is not None:
        autopilot_args += ["--signing-passphrase-file", str(signing_passphrase_file)]
    return autopilot_args, key


def _scenario_and_plan(
    scenario: str | os.PathLike[str],
    seed: int | None,
    mission: MissionFile,
    parameters: dict[str, float],
    timeout_s: float | None,
) -> tuple[Scenario, RunPlan]:
    """The scenario as the programs read it (the same file, the same seed) and the ground
    station's plan (:func:`run_sitl`'s arguments; the timeout from the mission when None).

    Raises
    ------
    SitlError
        An unreadable or invalid scenario (the programs stop on the same error).
    """
    from gcs.run_sequence import RunPlan
    from plant.scenario import ScenarioError, load_scenario

    try:
        scen = load_scenario(scenario)
    except (ScenarioError, OSError) as err:
        raise SitlError(str(err)) from err
    if seed is not None:
        scen = scen.with_overrides(seed=seed)
    if timeout_s is None:
        timeout_s = mission_timeout_s(mission.mission, parameters, scenario=scen)
    plan = RunPlan(
        tuple(mission.mission),
        tuple(mission.fence),
        tuple(mission.rally),
        parameters=parameters,
        timeout_s=timeout_s,
        arm_retry_s=ARM_RETRY_S,
        arm_attempts=math.ceil(READY_TIMEOUT_S / ARM_RETRY_S),
    )
    return scen, plan


def _write_outputs(
    out: Path,
    mission_name: str,
    mission: MissionFile,
    scen: Scenario,
    controller: str,
    result: RunResult,
    wall_s: float,
    *,
    plots: bool,
) -> dict[str, object]:
    """The run's summary (also ``summary.json``) and figures into ``out``, from the truth
    and obstacle logs the plant wrote there, both cut at the mission's completion."""
    from gcs.docking_metrics import load_impacts
    from gcs.log_end import end_logs_at
    from gcs.summary import summarize
    from plant.obstacles import load_obstacle_log

    truth_path, obstacles_path = out / "truth.csv", out / "obstacles.csv"
    if result.completed and result.t_complete_s is not None:
        end_logs_at((truth_path, obstacles_path), result.t_complete_s)
    rows = truth_rows(truth_path)
    obstacle_rows = load_obstacle_log(obstacles_path)
    summary = summarize(
        impacts_mps=load_impacts(truth_path),
        mission_name=mission_name,
        mission_items=mission.mission,
        scenario=scen,
        controller=controller,
        seed=scen.seed,
        result=result,
        truth_rows=rows,
        wall_s=wall_s,
        obstacle_rows=obstacle_rows,
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plots:
        plot_outputs(out, mission.mission, scen, rows, result, out / "run.tlog", obstacle_rows)
    return summary


def plot_outputs(
    out: Path,
    items,
    scenario: Scenario,
    rows: np.ndarray,
    result,
    tlog_path: Path,
    obstacle_rows: np.ndarray | None = None,
) -> None:
    """The figures of a run (:func:`gcs.plot.plot_run`) into ``out``, from its truth rows,
    mission items, tlog and, if given, the plant's obstacle log; nothing before the mission
    started."""
    from gcs.plot import plot_run  # matplotlib only when plotting (slow to import)
    from gcs.summary import mission_targets_ne, truth_between

    if result.t_start_s is None or len(rows) < 2:
        return
    truth = truth_between(rows, result.t_start_s, result.t_complete_s, scenario.name)
    home = (float(rows[0, 7]), float(rows[0, 8]))
    waypoints = [(float(truth.x[0]), float(truth.y[0])), *mission_targets_ne(items, scenario, home)]
    plot_run(
        out,
        truth=truth,
        tlog_path=tlog_path,
        waypoints_ne=waypoints,
        title=f"{scenario.name}",
        origin_rad=(scenario.origin_lat_rad, scenario.origin_lon_rad),
        obstacle_rows=obstacle_rows,
    )


def _parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="otter-sitl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="fly one mission in SITL")
    run.add_argument("mission", type=Path, help=".waypoints or .plan file")
    run.add_argument("--scenario", type=Path, default=Path("missions/default.toml"))
    run.add_argument("--controller", default="stc", choices=sorted(COURSE_CONTROLLER_VALUES))
    run.add_argument("--out", type=Path, default=Path("out/sitl"))
    run.add_argument("--seed", type=int, default=None)
    run.add_argument(
        "--speed", type=float, default=None, help="real-time factor (default lockstep)"
    )
    run.add_argument(
        "--timeout",
        type=float,
        default=None,
        help=f"mission time limit [s of simulated time from arming]; {TIMEOUT_HELP}",
    )
    run.add_argument("--gcs", action="append", default=[], help="extra autopilot GCS link URL")
    add_param_option(run, "set an autopilot parameter before the start, repeatable")
    run.add_argument(
        "--plant",
        default="udp",
        choices=PLANT_MODES,
        help="udp: otter-plant as its own process (default); internal: the plant core inside "
        "otter-autopilot (--sim), the same flight, faster",
    )
    run.add_argument(
        "--no-plots",
        action="store_true",
        help="skip the PNG figures (otter-gcs plot DIR/run.tlog draws them from the log at any "
        "time)",
    )
    add_link_faults_option(run, links=("plant", "gcs"))
    add_signing_options(run)
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; 0 when the mission completed, 1 when it did not, 2 for bad input."""
    args = _parse_args(argv)
    try:
        summary = run_sitl(
            args.mission,
            args.scenario,
            args.controller,
            args.out,
            seed=args.seed,
            speed=args.speed,
            timeout_s=args.timeout,
            extra_gcs=args.gcs,
            params=dict(args.param),
            plant=args.plant,
            plots=not args.no_plots,
            link_faults=args.link_faults,
            signing_key_file=args.signing_key,
            signing_passphrase_file=args.signing_passphrase_file,
        )
    except SitlError as err:
        print(f"otter-sitl: {err}", file=sys.stderr)
        return 2
    from gcs.summary import result_line

    print(f"otter-sitl: {result_line(summary)}; outputs in {args.out}", file=sys.stderr)
    return 0 if summary["completed"] else 1


def run() -> NoReturn:
    """The ``otter-sitl`` command: :func:`main`, its files closed, then out without the
    interpreter's teardown (:func:`plant.program_exit.exit_program`)."""
    exit_program(main())


if __name__ == "__main__":
    run()
