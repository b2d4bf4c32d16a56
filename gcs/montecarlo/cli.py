"""Command line of the Monte-Carlo study (thesis 5.3): ``montecarlo`` and ``report``.

``otter-gcs`` registers them with :func:`add_montecarlo_parsers` and :func:`add_report_parser`;
each parser sets ``func`` so the caller runs ``sys.exit(args.func(args))``. Until then
``python -m gcs.montecarlo`` takes the same arguments::

    otter-gcs montecarlo --missions missions/thesis.waypoints --runs 1000 \\
        --controllers pid,pidsmc,stc --seed 1 --workers 2 --db results.sqlite [--resume]
        [--scheduler tcp://HOST:PORT] [--timeout S] [--scenario missions/thesis_case1.toml]
        [--param STC_LAMBDA1=2 ...]
    otter-gcs montecarlo export results.sqlite results.csv
    otter-gcs montecarlo replay results.sqlite --run 17 --controller stc --out replay17
    otter-gcs report results.sqlite --out report/
    otter-gcs report results.sqlite lambda2.sqlite --out compare/   # changed vs baseline

Degrees appear only here (``--beta-c0``); the study holds radians.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
from collections.abc import Mapping
from pathlib import Path

from gcs.mission_file import MissionFile, format_plan, format_waypoints, read_mission_file
from gcs.mission_timeout import TIMEOUT_HELP
from gcs.montecarlo.database import (
    RUN_COLUMNS,
    DatabaseBusyError,
    ResultsDatabase,
    StudyMismatchError,
)
from gcs.montecarlo.study import (
    OBSTACLE_MODES,
    MissionSpec,
    Study,
    StudyDistributions,
    StudyError,
    describe_timeouts,
)
from gcs.param_option import add_param_option

__all__ = [
    "add_montecarlo_parsers",
    "add_report_parser",
    "build_study",
    "export_csv",
    "main",
    "replay_run",
]

#: The thesis' world (Case 1 statistics; each run overrides its current and obstacles).
DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "missions" / "thesis_case1.toml"


def build_study(
    mission_paths: list[str | Path],
    scenario_paths: list[str | Path],
    *,
    controllers: tuple[str, ...],
    seed: int,
    runs: int,
    distributions: StudyDistributions,
    timeout_s: float | None,
    parameters: Mapping[str, float] | None = None,
    obstacles_as: str = "radar",
    mission_timeouts_s: tuple[float, ...] = (),
) -> Study:
    """A :class:`Study` from mission files and base scenario files (one for all missions or
    one per mission).

    Raises
    ------
    StudyError
        Mismatched counts, unreadable files (the message names them), an invalid study
        (including a parameter the autopilot would refuse).
    """
    if len(scenario_paths) not in (1, len(mission_paths)):
        raise StudyError(
            f"--scenario: expected 1 file or one per mission ({len(mission_paths)}), "
            f"got {len(scenario_paths)}"
        )
    from plant.scenario import load_scenario  # numba with it: not for the other commands

    missions = []
    for k, path in enumerate(mission_paths):
        scenario_path = scenario_paths[0 if len(scenario_paths) == 1 else k]
        try:
            contents = read_mission_file(path)
            scenario = load_scenario(scenario_path)
        except (ValueError, OSError) as exc:
            raise StudyError(str(exc)) from exc
        missions.append(
            MissionSpec(
                Path(path).stem,
                contents.mission,
                scenario,
                fence=contents.fence,
                rally=contents.rally,
            )
        )
    return Study(
        tuple(missions),
        controllers=controllers,
        seed=seed,
        runs=runs,
        distributions=distributions,
        timeout_s=timeout_s,
        parameters=parameters or {},
        obstacles_as=obstacles_as,
        mission_timeouts_s=mission_timeouts_s,
    )


def export_csv(db_path: str | Path, out_path: str | Path) -> int:
    """Write every row of the database to a CSV file (header :data:`RUN_COLUMNS`); rows
    written. Floats are written with ``repr`` so that they read back bit for bit."""
    with (
        ResultsDatabase(db_path, create=False) as db,
        open(out_path, "w", newline="", encoding="utf-8") as fh,
    ):
        writer = csv.writer(fh)
        writer.writerow(RUN_COLUMNS)
        n = 0
        for row in db.iter_rows():
            writer.writerow(
                ["" if row[c] is None else (repr(row[c]) if isinstance(row[c], float) else row[c])
                 for c in RUN_COLUMNS]
            )  # fmt: skip
            n += 1
    return n


def replay_run(
    db_path: str | Path,
    run_index: int,
    controller: str,
    out_dir: str | Path,
    *,
    mission: str | None = None,
) -> dict[str, object]:
    """Fly one run of the study again as a full SITL over UDP (``gcs.sitl.run_sitl``), with
    its tlog, truth and plots in ``out_dir``; the SITL's summary.

    Writes ``out_dir/scenario.toml`` (the run's world, bit for bit,
    :func:`gcs.montecarlo.scenarios.scenario_to_toml`) and the mission file it flies.
    """
    from gcs.montecarlo.scenarios import draw_scenario, run_fence, scenario_to_toml
    from gcs.sitl import run_sitl

    with ResultsDatabase(db_path, create=False) as db:
        study = db.study()
    m = 0 if mission is None else study.mission_index(mission)
    if controller not in study.controllers:
        raise StudyError(
            f"--controller: expected one of {', '.join(study.controllers)}, got {controller!r}"
        )
    spec = study.missions[m]
    drawn = draw_scenario(study, m, run_index)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenario_path = out / "scenario.toml"
    scenario_path.write_text(scenario_to_toml(drawn.scenario), encoding="utf-8")
    fence = run_fence(study, m, drawn)
    if fence or spec.rally:
        mission_path = out / f"{spec.name}.plan"
        contents = MissionFile(spec.mission, fence, spec.rally)
        mission_path.write_text(format_plan(contents), encoding="utf-8")
    else:
        mission_path = out / f"{spec.name}.waypoints"
        mission_path.write_text(format_waypoints(spec.mission), encoding="utf-8")
    return run_sitl(
        mission_path,
        scenario_path,
        controller,
        out,
        seed=drawn.seed,
        timeout_s=study.mission_timeouts_s[m],
        params=dict(study.parameters),
    )


# ------------------------------------------------------------------------------ commands
def _pair(text: str, option: str, cast: type = float) -> tuple:
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{option}: expected MIN,MAX, got {text!r}")
    try:
        return cast(parts[0]), cast(parts[1])
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"{option}: expected numbers MIN,MAX, got {text!r}"
        ) from exc


def _timeouts(args: argparse.Namespace) -> tuple[float | None, tuple[float, ...]]:
    """(--timeout, the missions' limits): a resume without --timeout keeps what the study
    in --db recorded (a study of the old fixed default stays resumable), else each mission's
    own limit is computed."""
    if args.timeout is not None or not (args.resume or args.retry_errors):
        return args.timeout, ()
    if not Path(args.db).is_file():
        return None, ()
    with ResultsDatabase(args.db, create=False) as db:
        stored = db.study()
    if stored.timeout_s is not None or len(stored.missions) != len(args.missions):
        return stored.timeout_s, ()
    return None, stored.mission_timeouts_s


def _cmd_run(args: argparse.Namespace) -> int:
    from gcs.montecarlo.progress import ProgressBar, final_table
    from gcs.montecarlo.runner import WorkerCodeError, default_workers, run_study
    from plant.scenario import ScenarioError

    if not args.missions:
        print("otter-gcs montecarlo: --missions FILES is required", file=sys.stderr)
        return 2
    d = StudyDistributions()
    try:
        distributions = dataclasses.replace(
            d,
            V_c0_min_mps=args.V_c0[0] if args.V_c0 else d.V_c0_min_mps,
            V_c0_max_mps=args.V_c0[1] if args.V_c0 else d.V_c0_max_mps,
            beta_c0_min_rad=math.radians(args.beta_c0[0]) if args.beta_c0 else d.beta_c0_min_rad,
            beta_c0_max_rad=math.radians(args.beta_c0[1]) if args.beta_c0 else d.beta_c0_max_rad,
            gauss_markov=not args.constant_current,
            obstacles_min=args.obstacles[0] if args.obstacles else d.obstacles_min,
            obstacles_max=args.obstacles[1] if args.obstacles else d.obstacles_max,
            R_o_min_m=args.R_o[0] if args.R_o else d.R_o_min_m,
            R_o_max_m=args.R_o[1] if args.R_o else d.R_o_max_m,
        )
        timeout_s, mission_timeouts_s = _timeouts(args)
        study = build_study(
            args.missions,
            args.scenario or [DEFAULT_SCENARIO],
            controllers=tuple(c.strip() for c in args.controllers.split(",") if c.strip()),
            seed=args.seed,
            runs=args.runs,
            distributions=distributions,
            timeout_s=timeout_s,
            parameters=dict(args.param),
            obstacles_as=args.obstacles_as,
            mission_timeouts_s=mission_timeouts_s,
        )
    except (StudyError, ScenarioError, StudyMismatchError) as exc:
        print(f"otter-gcs montecarlo: {exc}", file=sys.stderr)
        return 2
    workers = args.workers or default_workers()
    resume = args.resume or args.retry_errors
    with ResultsDatabase(args.db) as db:
        kept = db.done() if resume else set()
        if args.retry_errors:
            kept -= db.done("error")
    already = len(kept)
    total = len(study.tasks())
    bar = ProgressBar(total, min(already, total))
    where = args.scheduler or f"{workers} local worker{'s' if workers > 1 else ''}"
    changed = "".join(f", {name}={value:g}" for name, value in study.parameters)
    print(
        f"otter-gcs montecarlo: {total} runs ({len(study.missions)} mission(s) x {study.runs}"
        f" x {len(study.controllers)} controllers{changed}, mission timeout "
        f"{describe_timeouts(study)}) on {where} -> {args.db}",
        file=sys.stderr,
    )
    try:
        outcome = run_study(
            study,
            args.db,
            workers=workers,
            scheduler=args.scheduler,
            resume=resume,
            allow_code_change=args.allow_code_change,
            retry_errors=args.retry_errors,
            progress=bar,
        )
    except (StudyMismatchError, DatabaseBusyError, WorkerCodeError) as exc:
        print(f"otter-gcs montecarlo: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        bar.close()
        print("otter-gcs montecarlo: aborted; recorded rows are kept, --resume continues",
              file=sys.stderr)  # fmt: skip
        return 130
    bar.close()
    with ResultsDatabase(args.db) as db:
        print(final_table(db.iter_rows()))
    if outcome.interrupted:
        print("otter-gcs montecarlo: interrupted; recorded rows are kept, --resume continues",
              file=sys.stderr)  # fmt: skip
        return 130
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    try:
        n = export_csv(args.db, args.out)
    except OSError as exc:
        print(f"otter-gcs montecarlo export: {exc}", file=sys.stderr)
        return 2
    print(f"otter-gcs montecarlo export: {n} rows -> {args.out}", file=sys.stderr)
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from gcs.summary import result_line
    from plant.scenario import ScenarioError

    out = args.out or f"replay-run{args.run}-{args.controller}"
    try:
        summary = replay_run(args.db, args.run, args.controller, out, mission=args.mission)
    except (StudyError, ScenarioError, OSError) as exc:
        print(f"otter-gcs montecarlo replay: {exc}", file=sys.stderr)
        return 2
    print(
        f"otter-gcs montecarlo replay: run {args.run} {args.controller}: "
        f"{result_line(summary)} -> {out}",
        file=sys.stderr,
    )
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from gcs.montecarlo.comparison import write_comparison
    from gcs.montecarlo.report import write_report

    try:
        if len(args.db) == 1:
            path = write_report(args.db[0], args.out)
        else:
            path = write_comparison(args.db, args.out)
    except (StudyMismatchError, ValueError, OSError) as exc:
        print(f"otter-gcs report: {exc}", file=sys.stderr)
        return 2
    print(f"otter-gcs report: {path}", file=sys.stderr)
    return 0


def add_montecarlo_parsers(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``montecarlo`` (with ``export`` and ``replay``) to an ``add_subparsers()`` object."""
    p = subparsers.add_parser(
        "montecarlo",
        help="Monte-Carlo study over missions and random scenarios (thesis 5.3)",
        description="Fly runs x controllers of each mission with random currents and "
        "obstacles through the real autopilot code, into an SQLite database.",
    )
    p.add_argument("--missions", nargs="+", metavar="FILE", help=".waypoints or .plan files")
    p.add_argument(
        "--scenario",
        nargs="+",
        metavar="TOML",
        help=f"base scenario (one, or one per mission) [{DEFAULT_SCENARIO.name}]",
    )
    p.add_argument("--runs", type=int, default=10, help="runs per mission and controller [10]")
    p.add_argument("--controllers", default="pid,pidsmc,stc", help="[pid,pidsmc,stc]")
    p.add_argument("--seed", type=int, default=0, help="study seed [0]")
    p.add_argument("--workers", type=int, default=None, help="local workers [all cores]")
    p.add_argument("--db", default="results.sqlite", help="results database [results.sqlite]")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="Dask scheduler")
    p.add_argument("--resume", action="store_true", help="continue the study in --db")
    p.add_argument(
        "--allow-code-change", action="store_true", help="resume even if the code changed"
    )
    p.add_argument(
        "--retry-errors",
        action="store_true",
        help="resume, and fly the runs recorded as errors again (their rows are replaced)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        help=f"mission time limit [s of simulated time from arming]; {TIMEOUT_HELP}; a resume "
        "keeps the limits the study recorded",
    )
    p.add_argument(
        "--V-c0", dest="V_c0", type=lambda t: _pair(t, "--V-c0"), metavar="MIN,MAX",
        help="initial current speed range [m/s] [0,0.5]",
    )  # fmt: skip
    p.add_argument(
        "--beta-c0", dest="beta_c0", type=lambda t: _pair(t, "--beta-c0"), metavar="MIN,MAX",
        help="initial current direction range [deg] [-180,180]",
    )  # fmt: skip
    p.add_argument(
        "--obstacles", type=lambda t: _pair(t, "--obstacles", int), metavar="MIN,MAX",
        help="obstacles per run [1,3]",
    )  # fmt: skip
    p.add_argument(
        "--R-o", dest="R_o", type=lambda t: _pair(t, "--R-o"), metavar="MIN,MAX",
        help="obstacle safe radius range [m] [2,3]",
    )  # fmt: skip
    p.add_argument(
        "--constant-current", action="store_true", help="no Gauss-Markov evolution (4.4)"
    )
    p.add_argument(
        "--obstacles-as",
        choices=OBSTACLE_MODES,
        default="radar",
        help="how the obstacles reach the autopilot: the plant's radar, or (radar off) fence "
        "exclusion circles uploaded with the fence protocol [radar]; recorded",
    )
    add_param_option(
        p, "autopilot parameter for every run (e.g. STC_LAMBDA1=2), repeatable; recorded"
    )
    p.set_defaults(func=_cmd_run)
    sub = p.add_subparsers(dest="montecarlo_command", metavar="{export,replay}")
    e = sub.add_parser("export", help="write the rows to CSV")
    e.add_argument("db", help="results database")
    e.add_argument("out", help="CSV file")
    e.set_defaults(func=_cmd_export)
    r = sub.add_parser("replay", help="fly one run again as a full SITL over UDP")
    r.add_argument("db", help="results database")
    r.add_argument("--run", type=int, required=True, help="run index")
    r.add_argument("--controller", required=True, help="pid, pidsmc or stc")
    r.add_argument("--mission", default=None, help="mission name [the first]")
    r.add_argument("--out", default=None, help="output folder [replay-runI-C]")
    r.set_defaults(func=_cmd_replay)
    return p


def add_report_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``report DB [DB ...] --out DIR`` to an ``add_subparsers()`` object."""
    p = subparsers.add_parser(
        "report",
        help="Table B.1, rates and Figs. 5.12-5.14 of a Monte-Carlo database; with more "
        "databases, each compared with the first (gcs.montecarlo.comparison)",
    )
    p.add_argument(
        "db", nargs="+", help="results database(s); the first is the baseline of a comparison"
    )
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_cmd_report)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m gcs.montecarlo {montecarlo,report} ...`` (the otter-gcs subcommands)."""
    parser = argparse.ArgumentParser(prog="python -m gcs.montecarlo")
    sub = parser.add_subparsers(dest="command", required=True)
    add_montecarlo_parsers(sub)
    add_report_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)
