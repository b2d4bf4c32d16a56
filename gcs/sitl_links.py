"""The two links a scripted SITL boat (:mod:`gcs.sitl_session`) runs over.

Both carry real MAVLink message objects between the ground station's cores and the real
autopilot node; they differ in who owns simulated time:

- :class:`MemoryLink` (``plant="internal"``): the plant core and the autopilot node in this
  process, wired as :mod:`gcs.inprocess` wires them (the plant's HIL message objects rounded
  as on the wire; ground-station messages packed and parsed). The link steps the plant itself,
  one h at a time, and looks at the ground station's condition after every step, so a wait
  ends on the very step its condition became true and ``step(seconds)`` stops exactly there.
  The link clock is simulated time, plus 1 ms for every exchange while the simulation is
  paused (the autopilot's lockstep pause while disarmed), as in the Monte-Carlo.
- :class:`UdpLink` (``plant="udp"``): ``otter-plant`` and ``otter-autopilot`` as their own
  processes (the plant's HIL link over UDP, DESIGN.md's three programs), the ground station a
  :class:`gcs.connection.VehicleConnection` on a free port. The plant owns simulated time in
  lockstep and runs as fast as the autopilot answers; the ground station cannot stop it
  between two steps, so it reads simulated time from the vehicle's messages
  (``time_boot_ms``, streamed every 20 ms of simulated time) and judges waits on it. A wait
  ends at the first message after its condition became true, and simulated time goes on while
  the test's next line runs (it stands still only while the boat is disarmed). The link clock
  of the protocol timers is the wall clock, as for ``otter-gcs``.

Both links call ``step(msg, now_s)`` with every message from the vehicle and ``step(None,
now_s)`` as a timer; what ``step`` returns goes to the vehicle.
"""

from __future__ import annotations

import copy
import os
import subprocess
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.node import COMPONENT_ID, AutopilotNode
from gcs.connection import VehicleConnection
from gcs.mavlink_wire import as_received
from gcs.parent_death import die_with_parent
from gcs.run_sequence import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from gcs.tlog import TlogWriter
from plant.hil import sensor_messages
from plant.scenario import Scenario
from plant.sim import PlantSim

#: What the ground station does with a vehicle message (or None: a timer tick).
Step = Callable[[mavlink.MAVLink_message | None, float], list]

#: Exchanges allowed while the simulation is paused before an operation counts as stuck.
MAX_PAUSED_EXCHANGES = 200_000
#: Link-clock advance of one exchange while the simulation is paused [s].
PAUSE_TICK_S = 1e-3
#: Plant steps between two node timer ticks while the simulation runs (0.1 s at 50 Hz).
NODE_TICK_STEPS = 5
#: Ground-station timer period over UDP [s of wall clock].
UDP_TICK_S = 0.02
#: Wall time without any message from the vehicle after which the UDP link counts as lost [s].
UDP_LINK_TIMEOUT_S = 10.0
#: Wall time without simulated time advancing, while disarmed and idle, after which the UDP
#: simulation counts as paused [s] (a loaded machine can stall a running one for a while).
UDP_PAUSE_S = 2.0
#: Wall time for the programs to start and the autopilot's first HEARTBEAT [s] (their
#: imports take long on a loaded machine).
UDP_START_TIMEOUT_S = 60.0


class LinkPaused(RuntimeError):  # noqa: N818 - a state, not a failure of the link
    """Simulated time stands still (the autopilot's lockstep pause) and nothing is in flight."""


class LinkDown(RuntimeError):  # noqa: N818
    """The vehicle stopped talking (a program died, or the in-memory exchange is stuck)."""


def _with_header(msg: mavlink.MAVLink_message, system: int) -> mavlink.MAVLink_message:
    msg._header = mavlink.MAVLink_header(msg.get_msgId(), 0, 0, 0, 0, system, COMPONENT_ID)
    return msg


class MemoryLink:
    """Plant core and autopilot node in this process (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        The world, with its seed.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        #: The HEARTBEAT the link waited for before it was ready (None: the session hears it).
        self.first_heartbeat: mavlink.MAVLink_message | None = None
        self.plant = PlantSim(scenario)
        self.node = AutopilotNode(None, pause_when_disarmed=True)
        self._vehicle = self.node.system_id
        self.rows: list[np.ndarray] = [self.plant.truth_row()]
        self._row_buffer = np.empty((4096, len(self.rows[0])))
        self._rows_copied = 0
        #: (link time [us], message) of every message either way, packed when saved.
        self.log: list[tuple[int, mavlink.MAVLink_message]] = []
        self._pause_offset_s = 0.0
        self._pressure_alt_m = scenario.origin_alt_m
        self._gnss_off: list[tuple[int, int]] = []
        self._steps_since_tick = 0
        self._answer = self._deliver(self.plant.initial_output)
        self._started = False

    # ------------------------------------------------------------------ clocks
    @property
    def sim_time_s(self) -> float:
        """Simulated time [s] (the plant's)."""
        return self.plant.time_s

    @property
    def sim_time_usec(self) -> int:
        """Simulated time [us]."""
        return self.plant.time_usec

    def link_time_s(self) -> float:
        """The protocol timers' clock [s]: simulated time plus the paused exchanges."""
        return self.plant.time_s + self._pause_offset_s

    @property
    def paused(self) -> bool:
        """True while the autopilot withholds its answer (lockstep pause)."""
        return self._answer is None

    # ------------------------------------------------------------------ faults
    def gnss_outage(self, start_usec: int, end_usec: int) -> None:
        """No GNSS/INS message reaches the autopilot for start <= t < end [us of sim time]
        (HIL_GPS and ATTITUDE dropped, as in a scenario outage)."""
        self._gnss_off.append((start_usec, end_usec))

    # ------------------------------------------------------------------ exchange
    def _deliver(self, out) -> mavlink.MAVLink_message | None:
        gnss = out.gnss
        if gnss is not None and any(a <= out.time_usec < b for a, b in self._gnss_off):
            gnss = None
        return self.node.handle_plant_messages(
            sensor_messages(out.imu, gnss, pressure_alt_m=self._pressure_alt_m)
        )

    def send(self, messages: Iterable[mavlink.MAVLink_message], step: Step) -> None:
        """Ground-station messages to the vehicle; its answers go back through ``step``."""
        now = self.link_time_s()
        outgoing: list = []
        for msg in messages:
            received = as_received(msg, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
            self.log.append((round(now * 1e6), received))
            outgoing += self.node.handle_gcs(received, now)
        self._to_ground(outgoing, step, now)

    def _to_ground(self, outgoing: list, step: Step, now: float) -> None:
        while outgoing:
            replies: list = []
            for item in outgoing:
                msg = _with_header(item.message, self._vehicle)
                self.log.append((round(now * 1e6), msg))
                replies += step(msg, now)
            outgoing = []
            for msg in replies:
                received = as_received(msg, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
                self.log.append((round(now * 1e6), received))
                outgoing += self.node.handle_gcs(received, now)

    def run(
        self,
        until: Callable[[], bool],
        step: Step,
        *,
        deadline_usec: int | None,
        busy: Callable[[], bool],
    ) -> bool:
        """Step the simulation until ``until()`` (True) or the deadline (False).

        Parameters
        ----------
        until : callable () -> bool
            Checked before the first step and after every step and exchange.
        step : Step
            The ground station.
        deadline_usec : int or None
            Simulated time at which to stop [us].
        busy : callable () -> bool
            True while the ground station waits for an answer; while the simulation is
            paused that is what may still change something.

        Raises
        ------
        LinkPaused
            The simulation is paused and the ground station is not ``busy``.
        LinkDown
            Paused for MAX_PAUSED_EXCHANGES exchanges with the ground station still busy.
        """
        if not self._started:
            self._started = True
            self._to_ground(self.node.drain(), step, self.link_time_s())
        paused = 0
        plant, node = self.plant, self.node
        while not until():
            if self._answer is not None:
                paused = 0
                if deadline_usec is not None and plant.time_usec >= deadline_usec:
                    return False
                controls = self._answer.controls
                out = plant.step_commands(controls[0], controls[1])
                self.rows.append(plant.truth_row())
                self._answer = self._deliver(out)
                now = self.link_time_s()
                self._to_ground(node.drain(), step, now)
                self._steps_since_tick += 1
                if self._steps_since_tick >= NODE_TICK_STEPS:
                    self._steps_since_tick = 0
                    self._to_ground(node.tick(now), step, now)
                self.send(step(None, now), step)
                if self._answer is None:
                    self._answer = node.release_actuator()
                    self._to_ground(node.drain(), step, now)
                continue
            # an armed boat releases the step it held (the arm came in between)
            self._answer = node.release_actuator()
            if self._answer is not None:
                self._to_ground(node.drain(), step, self.link_time_s())
                continue
            if not busy():
                raise LinkPaused(f"simulation paused at t={plant.time_s:.2f} s")
            paused += 1
            if paused > MAX_PAUSED_EXCHANGES:
                raise LinkDown(
                    f"simulation paused at t={plant.time_s:.2f} s for {paused} exchanges "
                    "with the ground station still waiting for an answer"
                )
            self._pause_offset_s += PAUSE_TICK_S
            now = self.link_time_s()
            self._to_ground(node.tick(now), step, now)
            self.send(step(None, now), step)
            self._answer = node.release_actuator()
            self._to_ground(node.drain(), step, now)
        return True

    def truth_rows(self) -> np.ndarray:
        """The true state of every step so far, (N, 17) in TRUTH_COLUMNS order (a view of a
        buffer that grows by doubling: a call costs the rows added since the last one)."""
        n, done = len(self.rows), self._rows_copied
        if n > len(self._row_buffer):
            grown = np.empty((max(2 * len(self._row_buffer), n), self._row_buffer.shape[1]))
            grown[:done] = self._row_buffer[:done]
            self._row_buffer = grown
        if n > done:
            self._row_buffer[done:n] = self.rows[done:n]
            self._rows_copied = n
        return self._row_buffer[:n]

    def write_tlog(self, path: Path) -> None:
        """Every message of the run, both ways, as a ``.tlog`` (link-clock timestamps)."""
        senders = {
            GCS_SYSTEM_ID: mavlink.MAVLink(None, srcSystem=GCS_SYSTEM_ID),
            self._vehicle: mavlink.MAVLink(None, srcSystem=self._vehicle),
        }
        with TlogWriter(path) as tlog:
            for t_usec, msg in self.log:
                if msg.get_msgbuf() is None or not len(msg.get_msgbuf()):
                    sender = senders[self._vehicle]
                    sender.srcComponent = COMPONENT_ID
                    msg = copy.copy(msg)
                    msg.pack(sender)
                tlog.write(msg, t_usec)

    def close(self) -> None:
        """Nothing to stop in memory."""


class UdpLink:
    """``otter-plant`` and ``otter-autopilot`` processes, the ground station over UDP.

    Parameters
    ----------
    scenario_path : Path
        Scenario file the plant reads (the caller writes the overridden scenario there).
    seed : int
        The plant's seed.
    run_dir : Path
        Where the programs' logs, ``truth.csv`` and ``run.tlog`` go.

    Raises
    ------
    LinkDown
        A program did not start, or no HEARTBEAT within UDP_START_TIMEOUT_S.
    """

    def __init__(self, scenario_path: Path, seed: int, run_dir: Path) -> None:
        from gcs.sitl import free_udp_port, program_commands, stop_program

        self._stop_program = stop_program
        self.run_dir = run_dir
        self.truth_path = run_dir / "truth.csv"
        self.tlog_path = run_dir / "run.tlog"
        # our socket first, on a port the kernel picks: nobody else can take it before us
        self.conn = VehicleConnection(
            "udpin:127.0.0.1:0",
            system_id=GCS_SYSTEM_ID,
            component_id=GCS_COMPONENT_ID,
            tlog_path=self.tlog_path,
            heartbeat_period_s=1e9,  # the session sends its own, so that it can fall silent
        )
        gcs_port = self.conn.local_port
        commands = program_commands(
            scenario_path,
            seed=seed,
            plant_port=free_udp_port(),
            gcs_port=gcs_port,
            truth_path=self.truth_path,
            obstacle_path=run_dir / "obstacles.csv",
            plant="udp",
        )
        self.processes: list[subprocess.Popen] = []
        self._logs = []
        self._closed = False
        try:
            for cmd, log_name in commands:
                log = open(run_dir / log_name, "w")  # noqa: SIM115 - closed in close()
                self._logs.append(log)
                self.processes.insert(
                    0,
                    subprocess.Popen(
                        cmd, stdout=log, stderr=subprocess.STDOUT, preexec_fn=die_with_parent
                    ),
                )
            self.first_heartbeat = self.conn.wait_heartbeat(UDP_START_TIMEOUT_S)
        except Exception as err:
            self.close()
            raise LinkDown(f"SITL programs did not start: {err} (logs in {run_dir})") from err
        self.sim_time_usec = 0
        self._last_heard = time.monotonic()
        self._sim_moved = time.monotonic()
        self._vehicle_armed = False

    @property
    def sim_time_s(self) -> float:
        """Simulated time [s], as the vehicle's last message stamped it."""
        return self.sim_time_usec * 1e-6

    def link_time_s(self) -> float:
        """The protocol timers' clock: wall time [s]."""
        return time.monotonic()

    def gnss_outage(self, start_usec: int, end_usec: int) -> None:
        """Not possible: the plant process owns its sensors."""
        raise NotImplementedError(
            "a GNSS outage during a run needs plant='internal': over UDP the otter-plant "
            "process owns its sensors; give gnss_outages=[(start_s, end_s)] to Sitl() instead"
        )

    def send(self, messages: Iterable[mavlink.MAVLink_message], step: Step) -> None:
        """Ground-station messages to the vehicle."""
        self.conn.send_all(messages)

    def _observe(self, msg: mavlink.MAVLink_message) -> None:
        if not self.conn.is_from_vehicle(msg):
            return
        now = time.monotonic()
        self._last_heard = now
        if msg.get_type() == "HEARTBEAT":
            self._vehicle_armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        time_ms = getattr(msg, "time_boot_ms", None)
        if time_ms is not None and time_ms * 1000 > self.sim_time_usec:
            self.sim_time_usec = time_ms * 1000
            self._sim_moved = now

    def run(
        self,
        until: Callable[[], bool],
        step: Step,
        *,
        deadline_usec: int | None,
        busy: Callable[[], bool],
    ) -> bool:
        """Serve the link until ``until()`` (True) or the vehicle's simulated time passes the
        deadline (False); the same contract as :meth:`MemoryLink.run`."""
        next_tick = time.monotonic()
        self._sim_moved = time.monotonic()
        for process in self.processes:
            if process.poll() is not None:
                raise LinkDown(f"{process.args[2]} exited with status {process.returncode}")
        while not until():
            now = time.monotonic()
            if deadline_usec is not None and self.sim_time_usec >= deadline_usec:
                return False
            if now - self._last_heard > UDP_LINK_TIMEOUT_S:
                raise LinkDown(
                    f"nothing from the autopilot for {now - self._last_heard:.1f} s "
                    f"(logs in {self.run_dir})"
                )
            if now - self._sim_moved > UDP_PAUSE_S and not busy() and not self._vehicle_armed:
                raise LinkPaused(f"simulation paused at t={self.sim_time_s:.2f} s")
            if now >= next_tick:
                self.conn.send_all(step(None, now))
                next_tick = max(next_tick + UDP_TICK_S, now)
                continue
            msg = self.conn.recv(next_tick - now)
            if msg is not None:
                self._observe(msg)
                self.conn.send_all(step(msg, time.monotonic()))
        return True

    def truth_rows(self) -> np.ndarray:
        """The rows the plant has written to ``truth.csv`` (N, 17): while the programs run,
        those up to the simulated time of the vehicle's last message (the plant is ahead of
        what the ground station has read), all of them once closed."""
        from gcs.sitl import truth_rows

        if not self.truth_path.exists():
            return np.empty((0, 17))
        try:
            rows = truth_rows(self.truth_path)
        except ValueError:  # fewer than two rows yet, or a row being written
            text = self.truth_path.read_text().splitlines()[1:]
            rows = np.array(
                [r.split(",") for r in text if r.count(",") == 16], dtype=float
            ).reshape(-1, 17)
        if self._closed:
            return rows
        return rows[rows[:, 0] <= self.sim_time_usec * 1e-6 + 1e-9]

    def close(self) -> None:
        """Stop the programs (the autopilot first: the plant waits for it), close the link."""
        self._closed = True
        for process in self.processes:
            self._stop_program(process)
        for log in self._logs:
            log.close()
        self.conn.close()


__all__ = ["LinkDown", "LinkPaused", "MemoryLink", "UdpLink"]
