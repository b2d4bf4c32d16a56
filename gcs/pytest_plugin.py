"""pytest plugin of otter-sitl (registered by the package's ``pytest11`` entry point).

A fixture factory ``sitl`` that starts a SITL boat per call, with the session's options::

    def test_mission_completes(sitl):
        with sitl("missions/thesis_case2.toml", seed=3) as boat:
            boat.upload("missions/thesis.waypoints")
            boat.arm(); boat.set_mode("AUTO")
            boat.wait_mode("HOLD", within_s=300)

``sitl(scenario, **kwargs)`` takes the arguments of :class:`gcs.sitl_session.Sitl`; the
plant defaults to ``--sitl-plant`` and every boat writes under
``--sitl-out/<module>.<test>[-n]``. When a test fails, each of its boats' tlog, truth,
summary and plots are written there and the report says where ("SITL outputs" section);
with ``--sitl-keep`` they are written for every test. Under pytest-xdist every test has its
own folder, the internal plant uses no socket, and a UDP boat's ground-station port is
chosen by the kernel: tests in parallel do not clash.

Options: ``--sitl-plant internal|udp`` (default internal), ``--sitl-keep``, ``--sitl-out DIR``
(default ``sitl-out`` in the current directory), ``--sitl-no-plots``.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

_SESSIONS = pytest.StashKey[list]()


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("otter-sitl", "SITL boats (otter-sitl)")
    group.addoption(
        "--sitl-plant",
        choices=("internal", "udp"),
        default="internal",
        help="plant of the sitl fixture's boats: internal (in the test process, fast) or udp "
        "(otter-plant and otter-autopilot processes); default internal",
    )
    group.addoption(
        "--sitl-keep",
        action="store_true",
        default=False,
        help="keep every SITL run's tlog, truth and plots, not only the failed ones",
    )
    group.addoption(
        "--sitl-out",
        default="sitl-out",
        help="folder of the kept SITL outputs, one sub-folder per test (default sitl-out)",
    )
    group.addoption(
        "--sitl-no-plots",
        action="store_true",
        default=False,
        help="keep tlog and truth of failed SITL runs but draw no figures",
    )


def _test_folder(item: pytest.Item) -> str:
    module = Path(str(item.path)).stem
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{module}.{item.name}").strip("_")


@pytest.fixture
def sitl(request: pytest.FixtureRequest) -> Iterator:
    """Factory of SITL boats: ``with sitl(scenario, **Sitl kwargs) as boat:``."""
    from gcs.sitl_session import Sitl

    config = request.config
    base = Path(config.getoption("--sitl-out")).resolve() / _test_folder(request.node)
    sessions: list[Sitl] = request.node.stash.setdefault(_SESSIONS, [])
    keep = config.getoption("--sitl-keep")

    def make(scenario="missions/default.toml", **kwargs) -> Sitl:
        n = len(sessions)
        kwargs.setdefault("plant", config.getoption("--sitl-plant"))
        kwargs.setdefault("keep", keep)
        kwargs.setdefault("plots", not config.getoption("--sitl-no-plots"))
        kwargs.setdefault("out_dir", base if n == 0 else base.with_name(f"{base.name}-{n}"))
        out = Path(kwargs["out_dir"])
        if out.exists():
            shutil.rmtree(out)  # a previous run's outputs are not this one's
        session = Sitl(scenario, discard_on_success=False, **kwargs)
        sessions.append(session)
        return session

    yield make
    report = request.node.stash.get(_REPORT, None)
    failed = report is not None and report.failed
    for session in sessions:
        if not failed and not session.keep:
            session.discard()


_REPORT = pytest.StashKey[pytest.TestReport]()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    outcome = yield
    report: pytest.TestReport = outcome.get_result()
    if report.when != "call":
        return
    item.stash[_REPORT] = report
    sessions = item.stash.get(_SESSIONS, [])
    if not sessions or not (report.failed or item.config.getoption("--sitl-keep")):
        return
    kept = []
    for session in sessions:
        where = session.kept_dir if session.kept_dir is not None else session.save_outputs()
        if where is not None:
            kept.append(str(where))
    if kept:
        report.sections.append(
            ("SITL outputs", "tlog, truth and plots of this test's SITL runs:\n" + "\n".join(kept))
        )
