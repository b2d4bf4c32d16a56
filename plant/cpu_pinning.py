"""``--cpu N`` of ``otter-plant`` and ``otter-autopilot``: run the program on one CPU.

In lockstep the plant and the autopilot take turns: each step one sends and blocks, the other
wakes, works and answers. They never run at the same time, so a second CPU gains them
nothing, and on two CPUs every step pays two cross-CPU wake-ups (an inter-processor
interrupt to an idle CPU, and on a virtual machine an exit to the hypervisor to run a halted
virtual CPU), which cost more than the step's work. On one CPU the woken program runs as soon
as the other blocks. ``otter-sitl`` and the ``Sitl`` API give the two programs of a UDP SITL
the same CPU (:mod:`gcs.lockstep_cpu`); the ground station stays free to run on another.
The flight does not depend on it: lockstep steps are the same on any CPU.
"""

from __future__ import annotations

import argparse
import os

__all__ = ["CpuPinningError", "add_cpu_option", "pin_to_cpu"]


class CpuPinningError(ValueError):
    """A CPU this process may not run on, or a platform without CPU affinity."""


def add_cpu_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--cpu N`` (default: any CPU the process may use)."""
    parser.add_argument(
        "--cpu",
        type=int,
        default=None,
        metavar="N",
        help="run on CPU N only (otter-sitl gives the plant and the autopilot of a lockstep "
        "SITL the same one: they take turns)",
    )


def pin_to_cpu(cpu: int | None) -> None:
    """Restrict this process (and the processes it starts later) to CPU ``cpu``; None leaves
    the affinity as it is.

    Raises
    ------
    CpuPinningError
        ``cpu`` is not one of the CPUs this process may use (its affinity mask, the
        container's CPU set), or the platform has no CPU affinity (only Linux has).
    """
    if cpu is None:
        return
    if not hasattr(os, "sched_setaffinity"):
        raise CpuPinningError(f"--cpu {cpu}: this platform has no CPU affinity (Linux only)")
    allowed = sorted(os.sched_getaffinity(0))
    if cpu not in allowed:
        raise CpuPinningError(
            f"--cpu {cpu}: not one of the CPUs this process may use "
            f"({', '.join(str(c) for c in allowed)})"
        )
    os.sched_setaffinity(0, {cpu})
