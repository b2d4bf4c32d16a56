"""The plant core inside the autopilot process: ``otter-autopilot --sim SCENARIO``.

The default SITL is docs/design.md's three programs, the plant and the autopilot exchanging
HIL_SENSOR / HIL_ACTUATOR_CONTROLS over UDP every 20 ms step. That round trip between two
Python processes (two process switches, five system calls, cold caches on every switch) is what
limits the lockstep's speed (``benchmarks/bench_sitl.py``). ArduPilot's own SITL gets its speed
by compiling the physics into the autopilot binary (``--model rover``, SIM_Rover) and keeping
MAVLink for the ground stations only; this is the same arrangement, opt-in:

- the plant core (:class:`plant.sim.PlantSim`, the scenario, its seed) steps inside this
  process, and its sensors reach the node as the fields of the HIL messages, without the
  message objects (:func:`plant.hil.step_records`: floats rounded to float32 as on the
  wire); the node's handlers of those messages take them, and answer with the two float32
  commands instead of a HIL_ACTUATOR_CONTROLS. The node, vehicle, filter, guidance and
  controllers run exactly as over UDP and the flight is bit for bit the one of the three
  programs (``tests/sitl/test_sitl_runs.py``);
- the ground stations talk to it over UDP as to any ``otter-autopilot``;
- lockstep: the plant steps as soon as the node answers and stands still while the node
  withholds its answer (disarmed), as the UDP plant does; ``--speed X`` steps on the wall clock
  and holds the last command, zero after 0.5 s of simulated time without one, as
  ``otter-plant --speed`` does;
- the truth log is the plant's (:class:`plant.truth_log.TruthLogWriter`); its rows are formatted
  by its formatter process, on another core, not between steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from autopilot.node.node import AutopilotNode
from autopilot.node.process import SELECT_TIMEOUT_S, AutopilotProcess
from autopilot.node.quiet_steps import AFTER_PLANT, QuietSteps
from plant.hil import step_records
from plant.obstacles import open_obstacle_log
from plant.scenario import Scenario
from plant.sim import PlantSim, StepOutput, command_is_stale
from plant.truth_log import TruthLogWriter

#: The node's answer to a step: the propeller commands (left, right) in [-1, 1].
_Answer = tuple[float, float]

#: Wall time between two looks at the ground-station sockets while the simulation runs [s].
#: The flight does not depend on the ground station while it runs (commands that change it,
#: a mode switch say, arrive at a wall-clock instant in any SITL); a look is a system call, so
#: it is made every 2 ms of wall time, not every 20 ms step (a step lasts far less at speed).
GCS_POLL_S = 0.002
#: Quiet steps (``autopilot.node.quiet_steps``) in one call between two looks at the clock:
#: a fraction of GCS_POLL_S at the loop's speed.
QUIET_STEPS_PER_CALL = 40
_NO_LIMIT_USEC = 1 << 62
_NO_LIMIT = 1 << 62


class InternalPlant:
    """The plant core wired to an :class:`AutopilotNode` by the fields of the HIL messages:
    the one lockstep composition of the two, used by ``otter-autopilot --sim``, the
    in-process Monte-Carlo (``gcs.inprocess``) and the ``Sitl`` API's internal plant
    (``gcs.sitl_links.MemoryLink``). A step is the plant's advance with the node's answer,
    then the new sensors to the node; the callers differ only in when they stop and in how
    they serve the ground station between steps.

    Parameters
    ----------
    scenario : Scenario
        The world, with its seed.
    node : AutopilotNode
        The autopilot core that gets the sensors and answers them.
    truth_path : Path, optional
        Truth CSV (``plant.truth_log`` format: one row per simulated state, t = 0
        first).
    obstacle_path : Path, optional
        Obstacle CSV (:mod:`plant.obstacles`), as ``otter-plant --obstacle-log`` writes it.
    seed : int, optional
        Restart the plant with this seed (:meth:`plant.sim.PlantSim.reset`) instead of the
        scenario's.
    keep_truth : bool
        Keep every state in memory as well: :attr:`truth_rows` and :attr:`impacts` (the
        in-process runs, which read the truth back after the flight).

    Attributes
    ----------
    gps_disabled : bool
        SIM_GPS_DISABLE: from the next step on, no GNSS/INS message reaches the node, as in a
        scenario outage (the UDP plant's control link sets the same parameter).
    truth_rows : list of ndarray, shape (17,), or None
        With ``keep_truth``: the true state of every step, TRUTH_COLUMNS order, t = 0 first.
    impacts : list of float or None
        With ``keep_truth``: the plant's ``impact_mps`` of every row [m/s].
    """

    def __init__(
        self,
        scenario: Scenario,
        node: AutopilotNode,
        truth_path: Path | None,
        obstacle_path: Path | None = None,
        *,
        seed: int | None = None,
        keep_truth: bool = False,
    ) -> None:
        self.sim = PlantSim(scenario)
        self.node = node
        self.gps_disabled = False
        self._out: StepOutput = self.sim.initial_output if seed is None else self.sim.reset(seed)
        self.truth = TruthLogWriter(
            truth_path,
            obstacle_log=open_obstacle_log(obstacle_path, self.sim.world),
            impact=scenario.dock is not None,
            formatter_process=True,  # the plant never waits here: format on another core
        )
        self.truth.write(self.sim)
        self._quiet = QuietSteps(self.sim, node)
        self.truth_rows = [self.sim.truth_row()] if keep_truth else None
        self.impacts = [self.sim.impact_mps] if keep_truth else None
        self._pressure_alt_m = scenario.origin_alt_m
        self._answer = self._deliver()
        self._command = (0.0, 0.0)
        self._command_usec: int | None = None
        self.steps = 0
        self.stale_command_steps = 0

    @property
    def answer_due(self) -> bool:
        """True when the node has answered the current step (lockstep may go on)."""
        return self._answer is not None

    def _deliver(self) -> _Answer | None:
        """The current step's sensors to the node, in the UDP plant's sending order; the
        node's commands, or None while it withholds them."""
        return self.node.handle_plant_step(
            step_records(
                self._out, pressure_alt_m=self._pressure_alt_m, gps_disabled=self.gps_disabled
            )
        )

    def accept(self, answer: _Answer | None) -> None:
        """Commands the node released outside :meth:`_deliver` (after a ground-station
        message armed the boat, or on a link timer: :meth:`AutopilotNode.release_commands`)."""
        if answer is not None:
            self._answer = answer

    def step_lockstep(self) -> None:
        """Integrate one step with the node's answer and deliver the next sensors.

        Raises
        ------
        RuntimeError
            If called without an answer (see :attr:`answer_due`).
        """
        answer = self._answer
        if answer is None:
            raise RuntimeError("lockstep step without the autopilot's answer")
        self._advance(*answer)

    def step_realtime(self) -> None:
        """Integrate one step with the last command (zero once stale), deliver the sensors."""
        if self._answer is not None:
            self._command = self._answer
            self._command_usec = self.sim.time_usec
        stale = command_is_stale(self._command_usec, self.sim.time_usec)
        if stale and self._command_usec is not None:
            self.stale_command_steps += 1
        self._advance(*((0.0, 0.0) if stale else self._command))

    def step_quietly(self, limit_usec: int = _NO_LIMIT_USEC, max_steps: int = _NO_LIMIT) -> None:
        """Lockstep steps, at least one while the simulated time is below ``limit_usec``
        [us]: the quiet ones that follow (``autopilot.node.quiet_steps``, at most
        ``max_steps``) in one compiled loop, then the step that ends them as
        :meth:`step_lockstep` makes it. For a loop of steps with no exchange with the ground
        station between them.

        Raises
        ------
        RuntimeError
            If called without an answer (see :attr:`answer_due`).
        """
        if self._answer is None:
            raise RuntimeError("lockstep step without the autopilot's answer")
        quiet = self._quiet
        made, how = quiet.run(limit_usec, max_steps, not self.gps_disabled)
        if made:
            self._quiet_steps_made(made)
            if made >= max_steps:
                return
        if how == AFTER_PLANT:
            self._stepped(quiet.finish_plant_step())
        elif self.sim.time_usec < limit_usec:
            self._advance(*self._answer)

    def _quiet_steps_made(self, made: int) -> None:
        """The truth rows of ``made`` quiet steps; the node's answer to the last."""
        quiet, truth = self._quiet, self.truth
        self.steps += made
        if not truth.discards:
            for row, impact in zip(quiet.truth_rows, quiet.impacts, strict=True):
                truth.write_step(float(row[0]), row, impact)  # row[0]: the step's PlantSim.time_s
        if self.truth_rows is not None:
            self.truth_rows.extend(quiet.truth_rows)
            self.impacts.extend(quiet.impacts)
        self._answer = self.node.answered_commands
        self._out = quiet.step_output()

    def _advance(self, c_left: float, c_right: float) -> None:
        self._stepped(self.sim.step_commands(c_left, c_right))

    def _stepped(self, out: StepOutput) -> None:
        """The step that gave ``out``: its truth row, its sensors to the node."""
        self._out = out
        self.steps += 1
        self.truth.write(self.sim)
        if self.truth_rows is not None:
            self.truth_rows.append(self.sim.truth_row())
            self.impacts.append(self.sim.impact_mps)
        self._answer = self._deliver()

    def close(self) -> None:
        """Write every truth row and close the log."""
        self.truth.close()

    def report(self) -> str:
        """One line for the autopilot's exit report: simulated time and step counts."""
        return (
            f"internal plant: t={self.sim.time_s:.3f} s steps={self.steps} "
            f"stale_command_steps={self.stale_command_steps}"
        )


def run_internal(
    process: AutopilotProcess,
    plant: InternalPlant,
    *,
    speed: float | None,
    keep_going: Callable[[], bool],
) -> None:
    """The event loop of ``otter-autopilot --sim``: the plant steps here, the ground stations
    are served over UDP.

    Parameters
    ----------
    process : AutopilotProcess
        The shell (its ground-station links, routing and link timers).
    plant : InternalPlant
        The plant core.
    speed : float or None
        None for lockstep, else the real-time factor (> 0).
    keep_going : callable () -> bool
        False once a stop was requested or the wall-clock duration is over.
    """
    wall_per_step = None if speed is None else plant.sim.h_s / speed
    start = time.monotonic()
    next_poll = start
    process.route(plant.node.drain())
    while keep_going():
        now = time.monotonic()
        if wall_per_step is None:
            if plant.answer_due:
                plant.step_quietly(max_steps=QUIET_STEPS_PER_CALL)
                process.route(plant.node.drain())
                if now < next_poll:
                    continue
                timeout = 0.0
            else:
                timeout = SELECT_TIMEOUT_S
        else:
            target = start + (plant.steps + 1) * wall_per_step
            if now >= target:
                plant.step_realtime()
                process.route(plant.node.drain())
                if now < next_poll:
                    continue
            timeout = max(0.0, min(target - now, SELECT_TIMEOUT_S))
        next_poll = now + GCS_POLL_S
        process.serve_gcs(process.wait_gcs(timeout))


def build_internal_plant(
    scenario_path: Path,
    seed: int | None,
    node: AutopilotNode,
    truth_path: Path | None,
    obstacle_path: Path | None = None,
) -> InternalPlant:
    """The internal plant from the command line's scenario file and seed.

    Raises
    ------
    plant.scenario.ScenarioError
        An unreadable or invalid scenario.
    """
    from plant.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    if seed is not None:
        scenario = scenario.with_overrides(seed=seed)
    return InternalPlant(scenario, node, truth_path, obstacle_path)
