"""Start-up of each program and the whole-process time of the thesis mission.

    .venv/bin/python benchmarks/bench_startup.py [--repeat 5] [--cold] [--only NAME,...]

Each figure is the median (with min and max) of ``--repeat`` whole processes started from the
venv's console scripts, as a user starts them, on free UDP ports of 127.0.0.1:

- ``otter-plant``: from the start of the process to its first HIL_SENSOR (the benchmark plays
  the autopilot and sends it a HEARTBEAT every 5 ms until it answers);
- ``otter-autopilot``: to its first HEARTBEAT on a ``udpout`` ground-station link (no plant);
- ``otter-autopilot --sim``: the same with the plant core inside;
- ``otter-gcs``: to its first HEARTBEAT on a ``udpout`` vehicle link (``watch``);
- ``--help`` of every program: the imports a command line pays before it can say anything;
- ``otter-sitl run missions/thesis.waypoints --scenario missions/thesis_case1.toml --plant
  internal|udp --no-plots``: the whole thesis mission, start to exit.

For the four "first message" figures it also prints the program's CPU time at that moment,
which a machine busy with other work inflates far less than the wall time; the header gives
the machine's load average when the benchmark started.

Warm means what ``make``'s install leaves: numba's cache and the sources' bytecode. The
benchmark byte-compiles ``plant``, ``autopilot`` and ``gcs`` first, as the install does (an
editable install leaves that to the first import, which does not write it where
``PYTHONDONTWRITEBYTECODE`` is set, and every start would compile the modules from source).

``--cold`` gives every process an empty numba cache (``NUMBA_CACHE_DIR``): what the first run
after an install costs, when every kernel is compiled.
"""

from __future__ import annotations

import argparse
import compileall
import contextlib
import math
import os
import select
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SCENARIO = ROOT / "missions" / "thesis_case1.toml"
MISSION = ROOT / "missions" / "thesis.waypoints"
#: Longest wait for one program's first message [s]; a slower start is reported as a failure.
DEADLINE_S = 120.0
#: CPU time of each program when its first message arrived [s]: what a loaded machine does not
#: inflate as it does the wall time.
CPU_SECONDS: list[float] = []


def _listener() -> tuple[socket.socket, int]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock, sock.getsockname()[1]


def _free_port() -> int:
    sock, port = _listener()
    sock.close()
    return port


def _cpu_s(pid: int) -> float:
    """User + system CPU time of a running process [s] (NaN where /proc is missing)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10.0)


def _first_message(
    cmd: list[str],
    sock: socket.socket,
    wanted: str,
    env: dict[str, str],
    poke: Callable[[], None] | None = None,
) -> float:
    """Seconds from starting ``cmd`` until a ``wanted`` message arrives on ``sock``; the
    process's CPU time [s] at that moment goes to :data:`CPU_SECONDS` (Linux)."""
    parser = mavlink.MAVLink(None)
    start = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        while time.perf_counter() - start < DEADLINE_S:
            if poke is not None:
                poke()
            readable, _, _ = select.select([sock], [], [], 0.005)
            if not readable:
                if proc.poll() is not None:
                    raise RuntimeError(f"{cmd[0]} exited with {proc.returncode} before {wanted}")
                continue
            data = sock.recv(65535)
            elapsed = time.perf_counter() - start
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == wanted:
                    CPU_SECONDS.append(_cpu_s(proc.pid))
                    return elapsed
        raise RuntimeError(f"{cmd[0]}: no {wanted} within {DEADLINE_S:g} s")
    finally:
        _stop(proc)


def plant_ready(env: dict[str, str]) -> float:
    """otter-plant: start to first HIL_SENSOR."""
    sock, _ = _listener()
    port = _free_port()
    hello = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    packet = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0, 3
    ).pack(hello)

    def poke() -> None:
        with contextlib.suppress(ConnectionRefusedError):  # not bound yet
            sock.sendto(packet, ("127.0.0.1", port))

    cmd = [str(BIN / "otter-plant"), "--listen", f"udpin:127.0.0.1:{port}", "--scenario",
           str(SCENARIO)]  # fmt: skip
    with sock:
        return _first_message(cmd, sock, "HIL_SENSOR", env, poke)


def autopilot_ready(env: dict[str, str], *, sim: bool) -> float:
    """otter-autopilot (without a plant, or with --sim): start to first HEARTBEAT."""
    sock, port = _listener()
    cmd = [str(BIN / "otter-autopilot"), "--gcs", f"udpout:127.0.0.1:{port}"]
    if sim:
        cmd += ["--sim", str(SCENARIO)]
    else:
        cmd += ["--plant", f"udpout:127.0.0.1:{_free_port()}"]
    with sock:
        return _first_message(cmd, sock, "HEARTBEAT", env)


def gcs_ready(env: dict[str, str]) -> float:
    """otter-gcs: start to its first HEARTBEAT towards a vehicle."""
    sock, port = _listener()
    cmd = [str(BIN / "otter-gcs"), "--connect", f"udpout:127.0.0.1:{port}", "watch",
           "--duration", "30"]  # fmt: skip
    with sock:
        return _first_message(cmd, sock, "HEARTBEAT", env)


def whole_process(cmd: list[str], env: dict[str, str]) -> float:
    """Seconds from start to exit of ``cmd`` (which must exit with status 0)."""
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited with {done.returncode}: {done.stderr[-500:]}")
    return elapsed


def thesis_mission(env: dict[str, str], plant: str) -> float:
    """``otter-sitl run`` of the thesis mission, start to exit."""
    with tempfile.TemporaryDirectory() as tmp:
        return whole_process(
            [str(BIN / "otter-sitl"), "run", str(MISSION), "--scenario", str(SCENARIO),
             "--plant", plant, "--no-plots", "--out", str(Path(tmp) / "out")],
            env,
        )  # fmt: skip


CASES: dict[str, Callable[[dict[str, str]], float]] = {
    "otter-plant: first HIL_SENSOR": plant_ready,
    "otter-autopilot: first HEARTBEAT": lambda env: autopilot_ready(env, sim=False),
    "otter-autopilot --sim: first HEARTBEAT": lambda env: autopilot_ready(env, sim=True),
    "otter-gcs: first HEARTBEAT": gcs_ready,
    **{
        f"{name} --help": (lambda env, n=name: whole_process([str(BIN / n), "--help"], env))
        for name in ("otter-plant", "otter-autopilot", "otter-gcs", "otter-sitl")
    },
    "otter-sitl run thesis --plant internal": lambda env: thesis_mission(env, "internal"),
    "otter-sitl run thesis --plant udp": lambda env: thesis_mission(env, "udp"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="processes per figure (5)")
    parser.add_argument("--cold", action="store_true", help="an empty numba cache every time")
    parser.add_argument(
        "--only", default="", help="comma-separated words; run the figures whose name has one"
    )
    args = parser.parse_args()
    for package in ("plant", "autopilot", "gcs"):
        compileall.compile_dir(ROOT / package, quiet=1)
    words = [w for w in args.only.split(",") if w]
    cases = {k: f for k, f in CASES.items() if not words or any(w in k for w in words)}
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"{'what':42s} {'median':>7s} {'min':>7s} {'max':>7s} {'cpu':>7s}  [s wall; cpu: "
          f"median CPU time of the program; {args.repeat} runs"
          f"{', cold numba cache' if args.cold else ''}; load average {load}]")  # fmt: skip
    for name, case in cases.items():
        times = []
        CPU_SECONDS.clear()
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as cache:
                env = {**os.environ, "MAVLINK20": "1"}
                if args.cold:
                    env["NUMBA_CACHE_DIR"] = cache
                times.append(case(env))
        cpu = f"{statistics.median(CPU_SECONDS):7.2f}" if CPU_SECONDS else f"{'':7s}"
        print(
            f"{name:42s} {statistics.median(times):7.2f} {min(times):7.2f} {max(times):7.2f} {cpu}",
            flush=True,
        )


if __name__ == "__main__":
    main()
