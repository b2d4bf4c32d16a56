"""Real ``otter-plant`` and ``otter-autopilot`` processes on free UDP ports, for the SITL tests.

Fixture factories (every process they start is stopped at teardown, also when the test
fails)::

    def test_x(start_autopilot, start_plant, tmp_path):
        plant = start_plant(SCENARIO, tmp_path / "truth.csv")
        ap = start_autopilot(tmp_path / "state", plant_url=plant.autopilot_url)
        with VehicleConnection(ap.client_urls[0]) as link: ...

``module_sitl_processes`` is the same for a whole test module (one start for many tests).
``gcs_urls`` of ``start_autopilot`` are the autopilot's own ``--gcs`` options; the helpers
:func:`gcs_link` / :func:`gcs_listen_link` make an (autopilot URL, client URL) pair on a free
port. Without a plant URL the autopilot sends its plant heartbeats to a free port where
nobody listens: it still answers ground stations (navigation not ready).

Tests outside ``tests/sitl`` (tests/gcs/test_*_udp.py) load this module by path and import
the fixtures into their namespace, because with ``--import-mode=importlib`` a conftest is
only seen below its own folder.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gcs.parent_death import die_with_parent

REPO = Path(__file__).resolve().parents[2]
#: SIGTERM -> exit wait before SIGKILL [s].
STOP_TIMEOUT_S = 5.0


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (bound to 0, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def gcs_link() -> tuple[str, str]:
    """(``--gcs udpout:...`` for the autopilot, ``udpin:...`` for the client) on a free port:
    the autopilot sends to the ground station, the QGroundControl default."""
    port = free_udp_port()
    return f"udpout:127.0.0.1:{port}", f"udpin:127.0.0.1:{port}"


def gcs_listen_link() -> tuple[str, str]:
    """(``--gcs udpin:...`` for the autopilot, ``udpout:...`` for clients) on a free port:
    any number of ground stations connect to the autopilot there."""
    port = free_udp_port()
    return f"udpin:127.0.0.1:{port}", f"udpout:127.0.0.1:{port}"


@dataclass
class RunningProcess:
    """One started program; its stdout and stderr go to ``log_path``.

    Attributes
    ----------
    name : str
        ``otter-plant`` or ``otter-autopilot``.
    proc : subprocess.Popen
    log_path : pathlib.Path
    """

    name: str
    proc: subprocess.Popen
    log_path: Path
    _log_file: object = field(repr=False, default=None)

    @property
    def running(self) -> bool:
        """True while the process has not exited."""
        return self.proc.poll() is None

    def log_text(self) -> str:
        """What the process printed so far."""
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def stop(self) -> int:
        """SIGTERM, wait up to STOP_TIMEOUT_S, then SIGKILL; the exit code. Idempotent."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(STOP_TIMEOUT_S)
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        return self.proc.returncode


@dataclass
class AutopilotProcess(RunningProcess):
    """A running ``otter-autopilot``.

    Attributes
    ----------
    gcs_urls : tuple of str
        Its ``--gcs`` options.
    client_urls : tuple of str
        For each, the URL a ground station connects with (udpin <-> udpout swapped).
    plant_url : str
        Its ``--plant`` option.
    state_dir : pathlib.Path or None
    """

    gcs_urls: tuple[str, ...] = ()
    client_urls: tuple[str, ...] = ()
    plant_url: str = ""
    state_dir: Path | None = None


@dataclass
class PlantProcess(RunningProcess):
    """A running ``otter-plant``.

    Attributes
    ----------
    port : int
        Its ``udpin`` port.
    autopilot_url : str
        ``udpout:127.0.0.1:PORT``: the autopilot's ``--plant`` option.
    truth_log : pathlib.Path
    """

    port: int = 0
    autopilot_url: str = ""
    truth_log: Path | None = None


def client_url_for(gcs_url: str) -> str:
    """The URL a ground station uses for the autopilot's ``--gcs gcs_url``."""
    scheme, _, address = gcs_url.partition(":")
    swapped = {"udpout": "udpin", "udpin": "udpout"}.get(scheme)
    if swapped is None:
        raise ValueError(f"gcs_url: expected udpin:HOST:PORT or udpout:HOST:PORT, got {gcs_url!r}")
    return f"{swapped}:{address}"


def _launch(name: str, module: str, args: Sequence[str], log_path: Path) -> tuple:
    log_file = log_path.open("w", encoding="utf-8")
    env = {**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=REPO,
        stdout=log_file,
        stderr=subprocess.STDOUT,
        env=env,
        preexec_fn=die_with_parent,  # a killed pytest leaves no program running
    )
    return proc, log_file


class SitlProcesses:
    """Starts autopilot and plant processes whose logs go to ``base_dir``; stop_all() ends
    every one of them (the fixtures call it at teardown).

    Parameters
    ----------
    base_dir : pathlib.Path
        Folder for the process logs (exists).
    """

    def __init__(self, base_dir: Path) -> None:
        self.base_dir = base_dir
        self.started: list[RunningProcess] = []

    def start_autopilot(
        self,
        state_dir: Path | None = None,
        gcs_urls: Sequence[str] | None = None,
        plant_url: str | None = None,
        params: Sequence[str | tuple[str, float]] = (),
        duration_s: float = 300.0,
        extra_args: Sequence[str] = (),
    ) -> AutopilotProcess:
        """Start ``otter-autopilot``.

        Parameters
        ----------
        state_dir : pathlib.Path, optional
            ``--state-dir``.
        gcs_urls : sequence of str, optional
            ``--gcs`` options; default one :func:`gcs_link` (it sends to a udpin client).
        plant_url : str, optional
            ``--plant``; default a free port where nobody listens.
        params : sequence of "NAME=VALUE" or (name, value)
            ``--param`` options.
        duration_s : float
            The process's own wall-clock limit [s] (a safety net should teardown not run).
        extra_args : sequence of str
            More options (``--link-faults``, ``--signing-key``, ...).
        """
        urls = tuple(gcs_urls) if gcs_urls is not None else (gcs_link()[0],)
        plant = plant_url if plant_url is not None else f"udpout:127.0.0.1:{free_udp_port()}"
        args = ["--plant", plant, "--duration", f"{duration_s:g}"]
        for url in urls:
            args += ["--gcs", url]
        if state_dir is not None:
            args += ["--state-dir", str(state_dir)]
        for param in params:
            text = param if isinstance(param, str) else f"{param[0]}={param[1]:g}"
            args += ["--param", text]
        args += list(extra_args)
        log_path = self.base_dir / f"autopilot-{len(self.started)}.log"
        proc, log_file = _launch("otter-autopilot", "autopilot.node.process", args, log_path)
        process = AutopilotProcess(
            "otter-autopilot",
            proc,
            log_path,
            log_file,
            gcs_urls=urls,
            client_urls=tuple(client_url_for(u) for u in urls),
            plant_url=plant,
            state_dir=state_dir,
        )
        self.started.append(process)
        return process

    def start_plant(
        self,
        scenario: Path | str,
        truth_log: Path | str,
        duration_s: float = 300.0,
        extra_args: Sequence[str] = (),
    ) -> PlantProcess:
        """Start ``otter-plant`` on a free udpin port (``duration_s`` in simulated s)."""
        port = free_udp_port()
        args = [
            "--listen",
            f"udpin:127.0.0.1:{port}",
            "--scenario",
            str(scenario),
            "--truth-log",
            str(truth_log),
            "--duration",
            f"{duration_s:g}",
            *extra_args,
        ]
        log_path = self.base_dir / f"plant-{len(self.started)}.log"
        proc, log_file = _launch("otter-plant", "plant.process", args, log_path)
        process = PlantProcess(
            "otter-plant",
            proc,
            log_path,
            log_file,
            port=port,
            autopilot_url=f"udpout:127.0.0.1:{port}",
            truth_log=Path(truth_log),
        )
        self.started.append(process)
        return process

    def stop_all(self) -> None:
        """Stop every started process, the last started first."""
        for process in reversed(self.started):
            process.stop()


@pytest.fixture
def sitl_processes(tmp_path: Path) -> Iterator[SitlProcesses]:
    """A :class:`SitlProcesses` for one test."""
    processes = SitlProcesses(tmp_path)
    try:
        yield processes
    finally:
        processes.stop_all()


@pytest.fixture(scope="module")
def module_sitl_processes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SitlProcesses]:
    """A :class:`SitlProcesses` shared by the tests of one module (one autopilot start for
    many protocol tests)."""
    processes = SitlProcesses(tmp_path_factory.mktemp("sitl"))
    try:
        yield processes
    finally:
        processes.stop_all()


@pytest.fixture
def start_autopilot(sitl_processes: SitlProcesses):
    """Factory ``start_autopilot(state_dir=None, gcs_urls=None, plant_url=None, params=(),
    duration_s=300.0) -> AutopilotProcess`` (see :meth:`SitlProcesses.start_autopilot`)."""
    return sitl_processes.start_autopilot


@pytest.fixture
def start_plant(sitl_processes: SitlProcesses):
    """Factory ``start_plant(scenario, truth_log, duration_s=300.0, extra_args=()) ->
    PlantProcess`` (see :meth:`SitlProcesses.start_plant`)."""
    return sitl_processes.start_plant


def wait_until(condition, timeout_s: float, what: str, poll_s: float = 0.05) -> None:
    """Poll ``condition()`` until True; AssertionError naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() >= deadline:
            raise AssertionError(f"{what}: not true within {timeout_s:g} s")
        time.sleep(poll_s)
