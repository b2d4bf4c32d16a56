"""The ``--param NAME=VALUE`` option of the ground-station commands (``otter-gcs run``,
``otter-sitl run``, ``otter-gcs montecarlo``): one parameter assignment, repeatable, as
MAVProxy's ``param set NAME VALUE`` takes it. Names are upper-cased (MAVLink param_ids are);
whether the name exists and the value is in range is for the vehicle's table to say.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["add_param_option", "parse_assignment"]


def parse_assignment(text: str) -> tuple[str, float]:
    """``"NAME=VALUE"`` -> ``("NAME", value)``; an argparse type.

    Raises
    ------
    argparse.ArgumentTypeError
        No ``=``, an empty name, a value that is not a finite number.
    """
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"--param {text!r}: expected NAME=VALUE")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {text!r}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"--param {text!r}: expected a finite value")
    return name.strip().upper(), number


def add_param_option(parser: argparse.ArgumentParser, help_text: str) -> None:
    """Add the repeatable ``--param NAME=VALUE`` to ``parser`` (``args.param``: a list of
    (name, value) pairs, in the order given)."""
    parser.add_argument(
        "--param",
        action="append",
        type=parse_assignment,
        default=[],
        metavar="NAME=VALUE",
        help=help_text,
    )
