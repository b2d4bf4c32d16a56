"""How each program's command line ends: its status, without the interpreter's teardown.

A program that has loaded the numba kernels spends a noticeable part of a short SITL run
tearing the interpreter down (freeing every module, the LLVM objects of the kernels) after
its work is done and its files are closed; a test or a script that starts the programs
waits for exactly that. ``exit_program`` flushes the standard streams and leaves at once,
as ``os._exit`` does. It is for the ``if __name__ == "__main__"`` end of a program only:
anything still buffered outside the standard streams (an open file, a thread) is lost, so
``main`` must have closed its files.
"""

from __future__ import annotations

import contextlib
import os
import sys
from typing import NoReturn


def exit_program(status: int) -> NoReturn:
    """Flush stdout and stderr, then end the process with ``status`` (0-255)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed or broken pipe
            stream.flush()
    os._exit(status)
