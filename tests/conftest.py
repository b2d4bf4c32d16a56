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
