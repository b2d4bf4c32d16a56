"""Execution of a Monte-Carlo study: one run, and the whole study on a pool or a Dask cluster.

One run (:func:`run_one`) is a pure function of (study, mission index, run index, controller):
it draws the run's scenario (:mod:`gcs.montecarlo.scenarios`), flies the mission in one process
through the real code paths (:func:`gcs.inprocess.run_in_process`: plant core, autopilot node,
ground-station sequence with the real mission and parameter protocols) and summarizes it from
the plant's truth (:func:`gcs.summary.summarize`, thesis 4.5 and 5.3). So the rows are the
same whatever executes them: one worker or many, a local process pool or Dask workers.

:func:`run_study` is the shell: it submits the missing runs (a bounded number in flight, so
memory stays flat in the number of runs), writes each row to the database as soon as it comes
back, and reports progress. A run that raises becomes an "error" row with its traceback and the
study goes on. Every task first checks that its worker runs the study's code
(:func:`run_checked`): a cluster node with another otter-sitl install, or a worker started
after the sources were edited, stops the study (:class:`WorkerCodeError`) instead of mixing
rows of two versions into one table. Ctrl-C stops submitting, waits for the runs in flight and
records them (a second Ctrl-C aborts at once); every recorded row stays committed. A worker
that dies takes its runs with it: they are retried once on a fresh pool, then recorded as
errors.
"""

from __future__ import annotations

import functools
import json
import math
import multiprocessing
import os
import signal
import threading
import traceback
from collections import Counter, deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES
from gcs.docking_metrics import DOCK_KEYS
from gcs.inprocess import run_in_process
from gcs.montecarlo.database import RUN_COLUMNS, ResultsDatabase
from gcs.montecarlo.scenarios import RunScenario, draw_scenario, plant_seed, run_fence
from gcs.montecarlo.study import Study, StudyError, code_version
from gcs.parent_death import die_with_parent
from gcs.run_sequence import RunPlan, quiet_streams
from gcs.summary import summarize

__all__ = [
    "StudyOutcome",
    "WorkerCodeError",
    "default_workers",
    "run_checked",
    "run_one",
    "run_study",
]

#: Runs in flight per worker: enough to keep workers busy, few enough to lose little on a kill.
IN_FLIGHT_PER_WORKER = 2
#: Times a run is submitted again after its worker died, before it is recorded as an error.
WORKER_DEATH_RETRIES = 1


class WorkerCodeError(StudyError):
    """A worker runs other code than the study (``code_version`` differs)."""


@functools.lru_cache(maxsize=1)
def _code_of_this_process() -> str:
    # Computed once per process: a forked worker inherits the parent's value, and runs the
    # parent's modules whatever the files say now; a spawned or remote worker reads the
    # files it imported.
    return code_version()


def run_checked(
    expected_code: str,
    run_function: Callable[..., dict],
    study: Study,
    mission_index: int,
    run_index: int,
    controller: str,
) -> dict:
    """``run_function(study, mission_index, run_index, controller)`` if this process runs
    ``expected_code`` (:func:`gcs.montecarlo.study.code_version`); what the executors submit.

    Raises
    ------
    WorkerCodeError
        This process runs other code: its rows would not belong to the study.
    """
    mine = _code_of_this_process()
    if mine != expected_code:
        raise WorkerCodeError(
            f"a worker runs {mine!r}, the study {expected_code!r}: install the same otter-sitl "
            f"on every worker (or restart the workers after editing the sources), then --resume"
        )
    return run_function(study, mission_index, run_index, controller)


def default_workers() -> int:
    """Workers by default: the cores this process may run on, >= 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _empty_row(study: Study, mission_index: int, run_index: int, controller: str) -> dict:
    row = dict.fromkeys(RUN_COLUMNS)
    row.update(
        mission_index=mission_index,
        mission=study.missions[mission_index].name,
        run_index=run_index,
        controller=controller,
        seed=plant_seed(study.seed, mission_index, run_index),
    )
    return row


def error_row(
    study: Study, mission_index: int, run_index: int, controller: str, error: str
) -> dict[str, object]:
    """The row of a run that raised (or whose worker died): status "error" and the text."""
    row = _empty_row(study, mission_index, run_index, controller)
    row.update(status="error", error=error)
    return row


def _plan(study: Study, mission_index: int, controller: str, drawn: RunScenario) -> RunPlan:
    spec = study.missions[mission_index]
    return RunPlan(
        spec.mission,
        run_fence(study, mission_index, drawn),
        spec.rally,
        parameters={**dict(study.parameters), "CRS_CTRL": COURSE_CONTROLLER_VALUES[controller]},
        streams=quiet_streams(),
        timeout_s=study.mission_timeouts_s[mission_index],
    )


def _db_value(value: object) -> object:
    """A summary value as SQLite stores it (booleans as 0/1)."""
    return int(value) if isinstance(value, bool) else value


def run_one(study: Study, mission_index: int, run_index: int, controller: str) -> dict:
    """Fly run ``run_index`` of mission ``mission_index`` with ``controller``; its row.

    Parameters
    ----------
    study : Study
        The study.
    mission_index : int
        Index into ``study.missions``.
    run_index : int
        Run number, >= 0.
    controller : str
        One of ``study.controllers``.

    Returns
    -------
    dict
        Values of :data:`gcs.montecarlo.database.RUN_COLUMNS`. Status "completed" if the
        vehicle reported the mission complete, "failed" if it did not (timeout), "error"
        (with the traceback in ``error``) if anything raised: the draw, the run or the
        summary. Never raises for a failing run, so one bad run cannot stop a study.
    """
    if controller not in study.controllers:
        raise StudyError(
            f"run_one: controller: expected one of {', '.join(study.controllers)}, "
            f"got {controller!r}"
        )
    row = _empty_row(study, mission_index, run_index, controller)
    try:
        drawn = draw_scenario(study, mission_index, run_index)
        row.update(
            V_c0_mps=drawn.V_c0_mps,
            beta_c0_deg=math.degrees(drawn.beta_c0_rad),
            n_obstacles=len(drawn.obstacles),
            obstacles=json.dumps([[o.north_m, o.east_m, o.radius_m] for o in drawn.obstacles]),
        )
        spec = study.missions[mission_index]
        run = run_in_process(drawn.scenario, _plan(study, mission_index, controller, drawn))
        summary = summarize(
            mission_name=spec.name,
            mission_items=spec.mission,
            scenario=drawn.scenario,
            controller=controller,
            seed=drawn.seed,
            result=run.sequence.result,
            truth_rows=run.truth,
            wall_s=run.wall_s,
            obstacle_rows=run.obstacles,
            impacts_mps=run.impacts,
        )
    except Exception as exc:  # recorded with its traceback: the study goes on without it
        row.update(status="error", error="".join(traceback.format_exception(exc)))
        return row
    row.update(
        status="completed" if summary["completed"] else "failed",
        completed=int(bool(summary["completed"])),
        reason=summary["reason"],
        duration_s=summary["duration_s"],
        cross_track_median_m=summary["cross_track_median_m"],
        cross_track_max_m=summary["cross_track_max_m"],
        route_cross_track_median_m=summary["route_cross_track_median_m"],
        course_error_median_deg=summary["course_error_median_deg"],
        los_course_error_median_deg=summary["los_course_error_median_deg"],
        energy=summary["energy"],
        path_length_m=summary.get("path_length_m"),
        extra_length_m=summary.get("extra_length_m"),
        final_distance_m=summary.get("final_distance_m"),
        legs_completed=summary.get("legs_completed"),
        legs_total=summary.get("legs_total"),
        waypoints_reached=json.dumps(summary["waypoints_reached"]),
        min_clearance_m=summary["min_clearance_m"],
        collisions=None if summary["min_clearance_m"] is None else summary["collisions"],
        replans=summary["replans"],
        replan_ms_max=summary["replan_ms_max"],
        **{k: _db_value(summary[k]) for k in DOCK_KEYS},
        wall_s=run.wall_s,
        real_time_factor=summary["real_time_factor"],
    )
    return row


@dataclass(frozen=True)
class StudyOutcome:
    """What :func:`run_study` did.

    Attributes
    ----------
    submitted : int
        Runs submitted in this call (the missing ones).
    recorded : int
        Rows written in this call.
    skipped : int
        Runs that had a row already (resume).
    interrupted : bool
        True if Ctrl-C stopped the study before every run was recorded.
    statuses : dict of str to int
        Rows written in this call by status.
    """

    submitted: int
    recorded: int
    skipped: int
    interrupted: bool
    statuses: dict[str, int]


def _init_worker() -> None:
    # Workers leave Ctrl-C to the parent, which drains the runs in flight before stopping,
    # and end with it: a worker outliving a killed study would hold its database lock.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()


def _pool_context() -> multiprocessing.context.BaseContext:
    """fork while this process has no other thread, else forkserver (or spawn).

    A forked worker starts with the autopilot, plant and pymavlink already imported, which a
    forkserver or spawned worker imports again (filterpy's scipy most of it; visible in
    ``benchmarks/bench_montecarlo.py``). fork is unsafe only with other
    threads alive (a lock held by one would stay held in the child), hence the check; a
    ProcessPoolExecutor with the fork method launches all its workers before its own thread.
    """
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


Task = tuple[int, int, str]


class _PoolExecutor:
    """A local process pool for :func:`_schedule`; a new pool after a worker died.

    A worker that dies breaks the whole pool: every run in flight fails with
    BrokenProcessPool. Each is submitted again (up to ``WORKER_DEATH_RETRIES`` times) on a
    fresh pool once the broken one is drained; a task refused at submission never started and
    costs no retry.
    """

    def __init__(self, study: Study, workers: int, run_function: Callable[..., dict], code: str):
        self.study, self.run_function, self.code = study, run_function, code
        self.limit = IN_FLIGHT_PER_WORKER * workers
        self._workers = workers
        self._context = _pool_context()
        self._deaths: Counter[Task] = Counter()
        self._pool: ProcessPoolExecutor | None = None
        self.healthy = False

    def open(self) -> None:
        """Start a pool."""
        self._pool = ProcessPoolExecutor(
            self._workers, mp_context=self._context, initializer=_init_worker
        )
        self.healthy = True

    def close(self, *, abandon: bool) -> None:
        """Shut the pool down; ``abandon``: do not wait for the runs still in flight."""
        assert self._pool is not None
        self._pool.shutdown(wait=not abandon, cancel_futures=True)

    def submit(self, task: Task) -> Future | None:
        """The future of ``task``, None if the pool broke since the last wait."""
        assert self._pool is not None
        try:
            return self._pool.submit(run_checked, self.code, self.run_function, self.study, *task)
        except BrokenProcessPool:
            self.healthy = False
            return None

    def wait(self, in_flight: Iterable[Future]) -> Iterable[Future]:
        """Block until at least one of ``in_flight`` is done; those that are."""
        done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
        return done

    def result(self, future: Future) -> dict:
        """The row of a done future; raises what the run raised."""
        return future.result()

    def lost(self, task: Task, exc: BaseException) -> str | None:
        """What a run that raised ``exc`` becomes: None to fly it again, else the error text of
        its row; an exception that is not a worker death is re-raised."""
        if not isinstance(exc, BrokenProcessPool):
            raise exc
        self.healthy = False
        self._deaths[task] += 1
        if self._deaths[task] > WORKER_DEATH_RETRIES:
            return "worker process died during the run"
        return None


class _DaskExecutor:
    """The workers of a Dask ``distributed`` scheduler for :func:`_schedule`.

    The study is scattered to every worker once; each task has a key made of the code version
    and the run, so that the scheduler's own retries (a lost worker) stay within this study.
    """

    def __init__(self, study: Study, scheduler: str, run_function: Callable[..., dict], code: str):
        self.study, self.scheduler, self.run_function, self.code = (
            study,
            scheduler,
            run_function,
            code,
        )
        self.limit = 0
        self.healthy = False

    def open(self) -> None:
        """Connect to the scheduler."""
        from distributed import Client, as_completed

        self._client = Client(self.scheduler)
        self.limit = IN_FLIGHT_PER_WORKER * max(1, len(self._client.scheduler_info()["workers"]))
        self._study = self._client.scatter(self.study, broadcast=True)
        self._token = self.code.split(":")[-1]
        self._completed = as_completed()
        self._iterator = iter(self._completed)
        self.healthy = True

    def close(self, *, abandon: bool) -> None:
        """Disconnect (the scheduler forgets the runs of this client)."""
        self._client.close()

    def submit(self, task: Task) -> Future:
        """The future of ``task`` on the cluster."""
        m, i, c = task
        future = self._client.submit(
            run_checked,
            self.code,
            self.run_function,
            self._study,
            m,
            i,
            c,
            key=f"otter-run-{self._token}-{m}-{i}-{c}",
        )
        self._completed.add(future)
        return future

    def wait(self, in_flight: Iterable[Future]) -> Iterable[Future]:
        """The next future that is done."""
        return (next(self._iterator),)

    def result(self, future: Future) -> dict:
        """The row of a done future (released from the cluster); raises what the task raised."""
        try:
            if future.status == "error":
                raise future.exception()
            return future.result()
        finally:
            future.release()

    def lost(self, task: Task, exc: BaseException) -> str:
        """The error text of a task the cluster lost: the run function never raises, so this
        is the scheduler giving up (KilledWorker after its retries)."""
        return f"dask: {type(exc).__name__}: {exc}"


def _schedule(
    executor: _PoolExecutor | _DaskExecutor,
    study: Study,
    tasks: Iterable[Task],
    on_row: Callable[[dict], None],
) -> bool:
    """Run ``tasks`` on ``executor``, at most ``executor.limit`` in flight; True if Ctrl-C
    stopped it.

    The first Ctrl-C stops submitting and waits for the runs in flight, which are recorded; a
    second one aborts at once. An executor that is no longer ``healthy`` gets no new task until
    its runs in flight are back, then it is closed and opened again for the rest.

    Raises
    ------
    WorkerCodeError
        After the runs in flight are recorded, if a worker ran other code.
    """
    pending = deque(tasks)
    stopping = False
    mismatch: WorkerCodeError | None = None
    while pending and not stopping:
        executor.open()
        in_flight: dict = {}
        try:
            while in_flight or (pending and not stopping and executor.healthy):
                while pending and not stopping and executor.healthy:
                    if len(in_flight) >= executor.limit:
                        break
                    task = pending.popleft()
                    future = executor.submit(task)
                    if future is None:
                        pending.appendleft(task)
                        break
                    in_flight[future] = task
                if not in_flight:
                    break
                try:
                    done = executor.wait(in_flight)
                except KeyboardInterrupt:
                    if stopping:
                        raise
                    stopping = True
                    continue
                for future in done:
                    task = in_flight.pop(future)
                    try:
                        row = executor.result(future)
                    except WorkerCodeError as exc:
                        mismatch, stopping = exc, True
                        continue
                    except Exception as exc:
                        error = executor.lost(task, exc)
                        if error is None:
                            pending.appendleft(task)
                        else:
                            on_row(error_row(study, *task, error))
                        continue
                    on_row(row)
        finally:
            executor.close(abandon=bool(in_flight))
    if mismatch is not None:
        raise mismatch
    return stopping


def run_study(
    study: Study,
    db_path: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    allow_code_change: bool = False,
    retry_errors: bool = False,
    progress: Callable[[dict], None] | None = None,
    run_function: Callable[..., dict] = run_one,
) -> StudyOutcome:
    """Run every missing (mission, run, controller) of ``study`` into the database.

    Parameters
    ----------
    study : Study
        The study; recorded in the database on first use, checked on resume.
    db_path : str or Path
        The SQLite file (created if missing).
    workers : int, optional
        Worker processes of the local pool, >= 1 (default: all cores). Ignored with
        ``scheduler``.
    scheduler : str, optional
        Address of a Dask ``distributed`` scheduler (``tcp://HOST:PORT``): run there instead
        of on a local pool.
    resume : bool
        Continue a study already in the database (only the missing runs are flown).
    allow_code_change : bool
        Resume even if the code version differs from the recorded one.
    retry_errors : bool
        Fly again the runs recorded as "error" (a worker that died twice, a bug since fixed);
        each error row is replaced when its new row arrives. "failed" runs (timeouts) are
        results and stay.
    progress : callable, optional
        Called with every row as it is recorded (e.g. :class:`gcs.montecarlo.progress
        .ProgressBar`).
    run_function : callable
        ``f(study, mission_index, run_index, controller) -> row``, picklable by reference;
        :func:`run_one` unless a caller wraps it.

    Raises
    ------
    gcs.montecarlo.database.StudyMismatchError
        The database holds another study, or one already and ``resume`` is False.
    gcs.montecarlo.database.DatabaseBusyError
        Another study is writing to the database.
    WorkerCodeError
        A worker runs other code; the rows of the runs that finished are kept.
    StudyError
        ``workers`` < 1.
    """
    if workers is None:
        workers = default_workers()
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise StudyError(f"run_study: workers: expected an integer >= 1, got {workers!r}")
    # One BLAS thread per worker: the runs are small, and more threads only compete for cores.
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    statuses: Counter[str] = Counter()
    code = _code_of_this_process()
    with ResultsDatabase(db_path, writer=True) as db:
        db.record_study(study, code, resume=resume, allow_code_change=allow_code_change)
        done = db.done()
        retry = db.done("error") if retry_errors else set()
        tasks = [t for t in study.tasks() if t not in done or t in retry]

        def on_row(row: dict) -> None:
            key = (row["mission_index"], row["run_index"], row["controller"])
            db.insert(row, replace_error=key in retry)
            statuses[row["status"]] += 1
            if progress is not None:
                progress(row)

        if scheduler is not None:
            executor = _DaskExecutor(study, scheduler, run_function, code)
        else:
            executor = _PoolExecutor(study, workers, run_function, code)
        interrupted = _schedule(executor, study, tasks, on_row) if tasks else False
    return StudyOutcome(
        submitted=len(tasks),
        recorded=sum(statuses.values()),
        skipped=len(study.tasks()) - len(tasks),
        interrupted=interrupted,
        statuses=dict(statuses),
    )
