"""Child processes that end with their parent (Linux ``PR_SET_PDEATHSIG``).

A killed ``otter-sitl`` (SIGKILL, a closed terminal) would otherwise leave the autopilot
flying in lockstep as fast as the CPU allows, its truth log growing by megabytes a second; a
killed Monte-Carlo study would leave its pool workers behind, holding the study database's
writer lock (``gcs.montecarlo.database``) so that ``--resume`` would refuse to start. The
kernel sends the child SIGTERM when the parent dies: the clean stop of our programs (logs
flushed), and the default end of a pool worker. Elsewhere than on Linux this is a no-op.
"""

from __future__ import annotations

import ctypes
import signal
import sys

__all__ = ["die_with_parent"]

_PR_SET_PDEATHSIG = 1  # <sys/prctl.h>


def _load_prctl():
    """libc's prctl, looked up once at import (in the parent: the child only calls it)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()


def die_with_parent() -> None:
    """Ask for SIGTERM when the parent process dies; call it in the child (a ``preexec_fn``
    before exec, or a pool worker's initializer)."""
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, signal.SIGTERM)
