"""What a Monte-Carlo study is: missions, controllers, seed and the scenario distributions.

Thesis 5 and 5.3: every iteration draws the initial current speed V_c and crab angle beta_c
"as a random value within the assumptions stated in 1.6" (V_c in [0, 0.5] m/s, beta_c in
[-180, 180] deg), lets them evolve as the Gauss-Markov process of 4.3, and places 1..n_max
obstacles of safe radius R_o in [R_o,min, R_o,max] on the original path (4.7.2, Table 4.6:
n_max = 3, R_o in [2, 3] m). The same random numbers are used for every controller.

The listing (Appendix C, ``MonteCarlo``) draws ``V_c = randi(50)/100`` and
``beta_c = randi(6) - pi`` (a grid of 0.01 m/s and whole radians); the text asks
for uniform draws, which is what :class:`StudyDistributions` does.

A :class:`Study` is a value: built once, recorded in the database (``gcs.montecarlo.database``),
and compared on ``--resume`` so that a resumed study cannot silently mix two definitions. Its
autopilot parameters are the "one thing changed" of a rerun (``--param STC_LAMBDA1=2``): set
with the real parameter protocol before every run's start, checked against the autopilot's
parameter table when the study is built so that a typo cannot become 30,000 error rows.
"""

from __future__ import annotations

import difflib
import hashlib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

from autopilot.vehicle.mission_items import MissionItem
from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES

if TYPE_CHECKING:  # the plant's scenario (and numba with it) only once a study is built
    from plant.scenario import Scenario

__all__ = [
    "OBSTACLE_MODES",
    "MissionSpec",
    "Study",
    "StudyDistributions",
    "StudyError",
    "checked_parameters",
    "code_version",
]

_SOURCE_PACKAGES = ("plant", "autopilot", "gcs")

#: How a study's obstacles reach the autopilot: the plant's radar, or fence exclusion circles.
OBSTACLE_MODES = ("radar", "fence")


class StudyError(ValueError):
    """A study definition is invalid; the message names the field, expected and actual value."""


def _finite(owner: str, name: str, value: object) -> float:
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise StudyError(f"{owner}.{name}: expected a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class StudyDistributions:
    """The random scenario of one run (thesis 4.3, 4.7.2, 5).

    Attributes
    ----------
    V_c0_min_mps, V_c0_max_mps : float
        Initial current speed V_c(0) ~ U[min, max] [m/s], 0 <= min <= max. Draws outside the
        base scenario's saturation [V_min, V_max] (4.5) make that run an error.
    beta_c0_min_rad, beta_c0_max_rad : float
        Initial direction the current flows toward beta_c(0) ~ U[min, max] [rad], NED from
        north clockwise, min <= max (default the full circle [-pi, pi]).
    gauss_markov : bool
        True: V_c and beta_c evolve by the Gauss-Markov process of the base scenario (4.4);
        False: the current is constant (``fixed``).
    obstacles_min, obstacles_max : int
        Number of obstacles ~ uniform integer in [min, max], 0 <= min <= max (thesis: 1..3).
    R_o_min_m, R_o_max_m : float
        Safe radius of each obstacle R_o ~ U[min, max] [m], 0 < min <= max (Table 4.6: 2, 3).
    obstacle_end_clearance_m : float
        Obstacle centres are drawn uniformly along the path's arc length, at least this far
        [m] from its first and last waypoint (the boat starts on the first, docks at the
        last), >= 0.
    """

    V_c0_min_mps: float = 0.0
    V_c0_max_mps: float = 0.5
    beta_c0_min_rad: float = -math.pi
    beta_c0_max_rad: float = math.pi
    gauss_markov: bool = True
    obstacles_min: int = 1
    obstacles_max: int = 3
    R_o_min_m: float = 2.0
    R_o_max_m: float = 3.0
    obstacle_end_clearance_m: float = 10.0

    def __post_init__(self) -> None:
        owner = "StudyDistributions"
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("int", int):
                if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                    raise StudyError(f"{owner}.{f.name}: expected an integer >= 0, got {value!r}")
            elif f.type in ("bool", bool):
                if not isinstance(value, bool):
                    raise StudyError(f"{owner}.{f.name}: expected a bool, got {value!r}")
            else:
                _finite(owner, f.name, value)
        if not 0.0 <= self.V_c0_min_mps <= self.V_c0_max_mps:
            raise StudyError(
                f"{owner}.V_c0_max_mps: expected 0 <= V_c0_min_mps <= V_c0_max_mps, got "
                f"[{self.V_c0_min_mps!r}, {self.V_c0_max_mps!r}] m/s"
            )
        if self.beta_c0_min_rad > self.beta_c0_max_rad:
            raise StudyError(
                f"{owner}.beta_c0_max_rad: expected >= beta_c0_min_rad = "
                f"{self.beta_c0_min_rad!r} rad, got {self.beta_c0_max_rad!r}"
            )
        if self.obstacles_min > self.obstacles_max:
            raise StudyError(
                f"{owner}.obstacles_max: expected >= obstacles_min = {self.obstacles_min}, "
                f"got {self.obstacles_max}"
            )
        if not 0.0 < self.R_o_min_m <= self.R_o_max_m:
            raise StudyError(
                f"{owner}.R_o_max_m: expected 0 < R_o_min_m <= R_o_max_m, got "
                f"[{self.R_o_min_m!r}, {self.R_o_max_m!r}] m"
            )
        if self.obstacle_end_clearance_m < 0.0:
            raise StudyError(
                f"{owner}.obstacle_end_clearance_m: expected >= 0 m, got "
                f"{self.obstacle_end_clearance_m!r}"
            )

    def as_dict(self) -> dict[str, float | int | bool]:
        """The fields by name (SI units, radians), for the database."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class MissionSpec:
    """One mission of a study and the base world it is flown in.

    Attributes
    ----------
    name : str
        Mission name (the file's stem), unique within a study.
    mission, fence, rally : tuple of MissionItem
        The plans uploaded with the mission protocol.
    scenario : Scenario
        The base world; each run overrides its current, obstacles, start pose and shore
        (:func:`gcs.montecarlo.scenarios.draw_scenario`).
    """

    name: str
    mission: tuple[MissionItem, ...]
    scenario: Scenario
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()

    def __post_init__(self) -> None:
        from plant.scenario import Scenario

        if not isinstance(self.name, str) or not self.name:
            raise StudyError(f"MissionSpec.name: expected a non-empty string, got {self.name!r}")
        for key in ("mission", "fence", "rally"):
            object.__setattr__(self, key, tuple(getattr(self, key)))
        if not self.mission:
            raise StudyError(f"MissionSpec.mission: mission {self.name!r} has no items")
        if not isinstance(self.scenario, Scenario):
            raise StudyError(
                f"MissionSpec.scenario: expected a Scenario, got {type(self.scenario).__name__}"
            )


@dataclass(frozen=True)
class Study:
    """A Monte-Carlo study: runs 0..runs-1 of every mission, each flown by every controller.

    Attributes
    ----------
    missions : tuple of MissionSpec
        At least one, names unique.
    controllers : tuple of str
        Course controllers, names of ``COURSE_CONTROLLER_VALUES`` (pid, pidsmc, stc), unique.
    seed : int
        Study seed, >= 0; run i's random numbers come from ``SeedSequence(seed,
        spawn_key=(mission_index, i))`` so any run can be recomputed alone.
    runs : int
        Runs per mission and controller, >= 1. Not part of the identity: a resumed study may
        ask for more runs (the first runs stay what they were).
    distributions : StudyDistributions
        The random scenario.
    timeout_s : float or None
        Longest mission [s of simulated time] from arming, > 0, for every mission; None: each
        mission's own (:func:`gcs.mission_timeout.mission_timeout_s` of its path, scenario and
        the study's parameters). A run that does not complete in it is recorded as "failed".
    mission_timeouts_s : tuple of float
        The limit each mission flies with [s], in mission order: what the study used, recorded
        with it. Empty: derived from ``timeout_s`` (a stored study gives its recorded values).
    parameters : tuple of (str, float)
        Autopilot parameters set before every run's start, in addition to CRS_CTRL (which
        the controller sets); a mapping is accepted. Stored sorted by name, each value as the
        autopilot's table holds it (float32-rounded, int for integer types). Empty: every
        parameter at its default.
    obstacles_as : str
        How the drawn obstacles reach the autopilot, one of :data:`OBSTACLE_MODES`: "radar"
        (the plant's radar sees them) or "fence" (the radar is off and they are uploaded as
        fence exclusion circles with the fence protocol).
    """

    missions: tuple[MissionSpec, ...]
    controllers: tuple[str, ...] = ("pid", "pidsmc", "stc")
    seed: int = 0
    runs: int = 1
    distributions: StudyDistributions = StudyDistributions()
    timeout_s: float | None = None
    parameters: tuple[tuple[str, float], ...] = ()
    obstacles_as: str = "radar"
    mission_timeouts_s: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "missions", tuple(self.missions))
        object.__setattr__(self, "controllers", tuple(self.controllers))
        if not self.missions:
            raise StudyError("Study.missions: expected at least one mission, got none")
        names = [m.name for m in self.missions]
        if len(set(names)) != len(names):
            raise StudyError(f"Study.missions: expected unique mission names, got {names}")
        if not self.controllers:
            raise StudyError("Study.controllers: expected at least one controller, got none")
        for c in self.controllers:
            if c not in COURSE_CONTROLLER_VALUES:
                raise StudyError(
                    f"Study.controllers: expected names from "
                    f"{', '.join(COURSE_CONTROLLER_VALUES)}, got {c!r}"
                )
        if len(set(self.controllers)) != len(self.controllers):
            raise StudyError(f"Study.controllers: expected unique names, got {self.controllers}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise StudyError(f"Study.seed: expected an integer >= 0, got {self.seed!r}")
        if not isinstance(self.runs, int) or isinstance(self.runs, bool) or self.runs < 1:
            raise StudyError(f"Study.runs: expected an integer >= 1, got {self.runs!r}")
        if not isinstance(self.distributions, StudyDistributions):
            raise StudyError(
                f"Study.distributions: expected StudyDistributions, got "
                f"{type(self.distributions).__name__}"
            )
        if self.timeout_s is not None and _finite("Study", "timeout_s", self.timeout_s) <= 0.0:
            raise StudyError(f"Study.timeout_s: expected > 0 s, got {self.timeout_s!r}")
        object.__setattr__(self, "parameters", checked_parameters(self.parameters))
        if self.obstacles_as not in OBSTACLE_MODES:
            raise StudyError(
                f"Study.obstacles_as: expected one of {', '.join(OBSTACLE_MODES)}, got "
                f"{self.obstacles_as!r}"
            )
        timeouts = tuple(self.mission_timeouts_s)
        if not timeouts:
            timeouts = tuple(self._mission_timeout_s(m) for m in self.missions)
        if len(timeouts) != len(self.missions):
            raise StudyError(
                f"Study.mission_timeouts_s: expected one per mission ({len(self.missions)}), "
                f"got {len(timeouts)}"
            )
        for value in timeouts:
            if _finite("Study", "mission_timeouts_s", value) <= 0.0:
                raise StudyError(f"Study.mission_timeouts_s: expected > 0 s, got {value!r}")
        object.__setattr__(self, "mission_timeouts_s", tuple(float(t) for t in timeouts))

    def _mission_timeout_s(self, mission: MissionSpec) -> float:
        if self.timeout_s is not None:
            return float(self.timeout_s)
        from gcs.mission_timeout import mission_timeout_s

        try:
            return mission_timeout_s(
                mission.mission, dict(self.parameters), scenario=mission.scenario
            )
        except ValueError as exc:
            raise StudyError(f"Study: mission {mission.name!r}: {exc}") from exc

    def mission_index(self, name: str) -> int:
        """Index of the mission called ``name``; StudyError if there is none."""
        for k, m in enumerate(self.missions):
            if m.name == name:
                return k
        raise StudyError(
            f"Study.missions: no mission {name!r}; expected one of "
            f"{', '.join(m.name for m in self.missions)}"
        )

    def tasks(self) -> list[tuple[int, int, str]]:
        """Every (mission_index, run_index, controller) of the study, run-major: run i of
        every controller before run i + 1, so an interrupted study has comparable rows."""
        return [
            (m, i, c)
            for m in range(len(self.missions))
            for i in range(self.runs)
            for c in self.controllers
        ]


def describe_timeouts(study: Study) -> str:
    """The missions' time limits in words: "300 s", or "508 s (thesis), 1560 s (harbour)
    from each mission's path"."""
    if study.timeout_s is not None:
        return f"{study.timeout_s:g} s"
    each = ", ".join(
        f"{t:g} s ({m.name})" for m, t in zip(study.missions, study.mission_timeouts_s, strict=True)
    )
    return f"{each} from each mission's path"


def checked_parameters(
    parameters: Mapping[str, float] | Iterable[tuple[str, float]],
) -> tuple[tuple[str, float], ...]:
    """``parameters`` as a study holds them: sorted by name, each value as the autopilot's
    parameter table stores it.

    Raises
    ------
    StudyError
        A name the autopilot does not declare, a value its table refuses (out of range, not
        an integer, not a listed enumeration value), a combination its configuration refuses,
        CRS_CTRL (the study's controllers set it), a parameter read only at start-up
        (``reboot_required``: setting it before a run would not take effect), or a name given
        twice.
    """
    # The autopilot's table is imported here, not at module level: building the parameter
    # table pulls in the estimator (slow imports) that reading a study does not need.
    from autopilot.vehicle.configuration import (
        VesselModel,
        build_configuration,
        default_parameter_table,
    )
    from autopilot.vehicle.parameters import ParameterError

    pairs = list(parameters.items() if isinstance(parameters, Mapping) else parameters)
    if not pairs:
        return ()
    names = [name for name, _ in pairs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise StudyError(f"Study.parameters: {', '.join(twice)} given more than once")
    if "CRS_CTRL" in names:
        raise StudyError(
            "Study.parameters: CRS_CTRL is set by the study's controllers (--controllers), "
            "not as a parameter"
        )
    vessel = VesselModel.otter()
    table = default_parameter_table(vessel)
    for name in names:
        if not isinstance(name, str) or name not in table:
            close = difflib.get_close_matches(str(name), table.names, n=3)
            hint = f"did you mean {' or '.join(close)}? " if close else ""
            raise StudyError(
                f"Study.parameters: {name!r} is not an autopilot parameter ({hint}see "
                f"docs/parameters.md)"
            )
        if table.spec(name).reboot_required:
            raise StudyError(
                f"Study.parameters: {name} is read at start-up only, so setting it before a "
                f"run would not take effect"
            )
    try:
        changed = table.update(dict(pairs))
        build_configuration(changed, vessel)
    except (ParameterError, ValueError) as exc:
        raise StudyError(f"Study.parameters: {exc}") from exc
    return tuple((name, changed.get(name)) for name in sorted(names))


def code_version() -> str:
    """The version of the code that flies the runs: package version and a digest of the
    ``plant``, ``autopilot`` and ``gcs`` sources, e.g. ``"otter-sitl 0.1.0 src:3f2a..."``.

    Recorded with a study; a resume under other code is refused (its rows would mix).
    """
    digest = hashlib.sha256()
    root = Path(__file__).resolve().parents[2]
    for package in _SOURCE_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return f"otter-sitl {metadata.version('otter-sitl')} src:{digest.hexdigest()[:16]}"
