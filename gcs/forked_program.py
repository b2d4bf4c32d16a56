"""A SITL program started as a fork of this process: its modules are loaded already.

A SITL test's ground station (:class:`gcs.sitl_links.UdpLink`) imports the plant core and the
autopilot node itself, and a process that has flown a boat has their compiled kernels loaded
too. ``otter-plant`` and ``otter-autopilot`` started with ``python -m`` would import all of it
again and load every kernel from numba's cache, before their first step, for every test. A
fork of the ground station runs the same program, the ``main(argv)`` of the same module with
the same command line, in its own process over the same UDP links, without that start: as a
zygote starts Android's apps, and as ``multiprocessing``'s fork start method starts its
workers. The numba kernels are the same machine code either way, so the flight is the same.

The child, before ``main``: its stdin from /dev/null, stdout and stderr to the program's log
(and Python's streams on them, none of the parent's buffers), none of the parent's other
files (as ``Popen`` closes them), the default SIGINT and SIGTERM (``main`` installs its own),
SIGTERM when the parent dies (:func:`gcs.parent_death.die_with_parent`), and the garbage
collector told to leave the parent's objects alone (``gc.freeze``), so that no object of the
parent's (a socket among them) is finalised in the child. It ends with ``os._exit`` and
``main``'s status, as the programs end (:mod:`plant.program_exit`): nothing of the parent's
(atexit handlers, buffered files, pytest's fixtures) runs in it.

:class:`ForkedProgram` answers as much of ``subprocess.Popen`` as the links use: ``args``,
``pid``, ``returncode``, ``poll``, ``wait``, ``send_signal``, ``terminate``, ``kill``.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import os
import signal
import subprocess
import sys
import time
import traceback
from collections.abc import Sequence
from typing import IO, NoReturn

from gcs.parent_death import die_with_parent

__all__ = ["FORKABLE_MODULES", "ForkedProgram", "start_program"]

#: The programs that may be forked: their ``main(argv)`` returns the exit status and closes
#: what it opened (each module's ``run`` adds only ``exit_program``).
FORKABLE_MODULES = frozenset({"plant.process", "autopilot.node.process"})
#: How often :meth:`ForkedProgram.wait` looks whether the child has ended [s].
_WAIT_POLL_S = 0.002


class ForkedProgram:
    """A program's ``main`` in a forked child (see the module docstring).

    Parameters
    ----------
    args : sequence of str
        The command line ``[python, "-m", module, *argv]``; ``module`` in FORKABLE_MODULES.
    log : file
        Where the child's stdout and stderr go.
    """

    def __init__(self, args: Sequence[str], log: IO) -> None:
        self.args = list(args)
        self.returncode: int | None = None
        module, argv = self.args[2], self.args[3:]
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        pid = os.fork()
        if pid == 0:
            _run_child(module, argv, log.fileno())
        self.pid = pid

    def poll(self) -> int | None:
        """The exit status (negative: killed by that signal), None while it runs."""
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid == self.pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the end at most ``timeout`` [s of wall time]; the exit status.

        Raises
        ------
        subprocess.TimeoutExpired
            Still running after ``timeout``.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(_WAIT_POLL_S)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        """Signal the child (nothing once it has ended and been waited for)."""
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        """SIGTERM: the program's clean stop."""
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        """SIGKILL, as a crash."""
        self.send_signal(signal.SIGKILL)


def _run_child(module: str, argv: list[str], log_fd: int) -> NoReturn:
    """The child's whole life: set up, ``main(argv)``, ``os._exit``."""
    status = 1
    try:
        gc.freeze()
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(log_fd, 1)
        os.dup2(log_fd, 2)
        sys.stdin = open(0, closefd=False)  # noqa: SIM115 - the child never closes them
        sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115
        sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
        # None of the parent's files, as ``Popen(close_fds=True)``: its sockets and the CPU
        # claims of its other SITLs (gcs.lockstep_cpu) must not live on in this child.
        os.closerange(3, os.sysconf("SC_OPEN_MAX"))
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD):
            signal.signal(sig, signal.SIG_DFL)
        die_with_parent()
        sys.argv = [module, *argv]
        # imported here: a program's module sets its environment (plant.process its
        # MAVLink dialect) for its own process, not for the ground station's later children
        status = int(importlib.import_module(module).main(argv))
    except SystemExit as stop:  # argparse's errors
        status = stop.code if isinstance(stop.code, int) else 1
    except BaseException:  # reported in the log, then the child ends
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
        os._exit(status)


def start_program(args: Sequence[str], log: IO) -> ForkedProgram | subprocess.Popen:
    """A SITL program: forked if it is ``python -m`` of a FORKABLE_MODULES module (see the
    module docstring), else ``subprocess.Popen`` as usual; stdout and stderr to ``log``,
    SIGTERM when this process dies."""
    args = list(args)
    if len(args) >= 3 and args[:2] == [sys.executable, "-m"] and args[2] in FORKABLE_MODULES:
        return ForkedProgram(args, log)
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, preexec_fn=die_with_parent)
