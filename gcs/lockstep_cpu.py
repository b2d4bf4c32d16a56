"""One CPU per UDP SITL for its lockstep pair, the plant and the autopilot.

The two take turns every step and never run at once, so on one CPU they lose nothing and save
two cross-CPU wake-ups a step (:mod:`plant.cpu_pinning`, which gives each program its
``--cpu``). Several SITLs at once (``pytest -n 2``, a script flying boats side by side) must
not share a CPU while another stands idle: each claims a CPU of its own, the first free one of
the CPUs this process may use, by an exclusive lock on a file per CPU in the temporary
directory. The lock lives as long as its open file: released when the SITL ends, and by the
kernel when the process holding it dies, so no claim outlives its run. With every CPU claimed,
or with one CPU only, a SITL claims none and its programs run where the scheduler puts them.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:  # no flock (Windows): no claims
    fcntl = None

__all__ = ["LockstepCpu", "claim_lockstep_cpu"]


class LockstepCpu:
    """A CPU claimed for one SITL's plant and autopilot, until :meth:`release`.

    Attributes
    ----------
    cpu : int or None
        The CPU for both programs' ``--cpu``; None when none was claimed (run unpinned).
    """

    def __init__(self, cpu: int | None, lock_file: int | None) -> None:
        self.cpu = cpu
        self._lock_file = lock_file

    def release(self) -> None:
        """Give the CPU back (closing the lock file drops the lock); idempotent."""
        if self._lock_file is not None:
            os.close(self._lock_file)
            self._lock_file = None

    def __enter__(self) -> LockstepCpu:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.release()


def _lock_path(directory: Path, cpu: int) -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return directory / f"otter-sitl-lockstep-cpu{cpu}-uid{uid}.lock"


def claim_lockstep_cpu(directory: Path | None = None) -> LockstepCpu:
    """Claim the first CPU no other SITL of this user holds, among those this process may use.

    Parameters
    ----------
    directory : Path, optional
        Where the lock files are (default: the temporary directory, shared by every process
        of the machine).

    Returns
    -------
    LockstepCpu
        The claim; its ``cpu`` is None with fewer than two usable CPUs, with every CPU
        claimed, or on a platform without CPU affinity or file locks.
    """
    if fcntl is None or not hasattr(os, "sched_getaffinity"):
        return LockstepCpu(None, None)
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) < 2:
        return LockstepCpu(None, None)
    directory = Path(tempfile.gettempdir()) if directory is None else directory
    for cpu in allowed:
        try:
            fd = os.open(_lock_path(directory, cpu), os.O_RDWR | os.O_CREAT, 0o600)
        except OSError:
            continue  # an unwritable directory or a foreign file: this CPU is not ours to claim
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return LockstepCpu(cpu, fd)
    return LockstepCpu(None, None)
