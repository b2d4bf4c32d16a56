"""Fixtures for every test folder: real otter-plant / otter-autopilot processes on free UDP
ports (defined in ``tests/support/sitl_support.py``, importable because pytest puts
``tests/support/`` on
``sys.path``, see pyproject.toml)."""

from sitl_support import (  # noqa: F401 - fixtures are registered by being imported here
    module_sitl_processes,
    sitl_processes,
    start_autopilot,
    start_plant,
)


def pytest_collection_modifyitems(items: list) -> None:
    """The ``longest`` tests first (in their collected order), the rest after them: the
    workers take tests in this order, and a long test taken last is the suite's tail."""
    items.sort(key=lambda item: item.get_closest_marker("longest") is None)
