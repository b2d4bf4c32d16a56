"""UDP SITL speed in lockstep (target: >= 200x real time), and the HIL wire codecs.

    .venv/bin/python benchmarks/bench_sitl.py [--repeat 3] [--controller stc]
                                              [--plant udp,internal] [--codec-only]

Flies ``otter-sitl run missions/thesis.waypoints --scenario missions/thesis_case1.toml
--controller stc --plant P`` (``gcs.sitl.run_sitl``) ``--repeat`` times per plant mode into
temporary folders and prints the real-time factor of each run (simulated time from arming to
completion over the wall time of the same span, as in summary.json) and their median:

- ``udp``: the plant, the autopilot and the ground station as three processes, HIL over UDP
  on 127.0.0.1 every step (docs/design.md's three programs);
- ``internal``: the plant core inside ``otter-autopilot --sim``, the ground station over UDP
  (ArduPilot's SITL arrangement, which its 200x is measured with).

It also prints microseconds per message of pymavlink's packer and parser against
:mod:`plant.hil_wire` for the four hot messages, the per-step cost of the lockstep link.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import timeit
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from plant.hil import actuator_controls_message, sensor_messages
from plant.hil_wire import HilDecoder, encode
from plant.sensors import GnssReading, ImuReading

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "missions" / "thesis.waypoints"
SCENARIO = ROOT / "missions" / "thesis_case1.toml"


def _step_messages() -> list[mavlink.MAVLink_message]:
    imu = ImuReading(
        1_000_000,
        np.array([0.1, -0.2, -9.81]),
        np.array([0.01, 0.02, -0.3]),
        np.array([0.1, 0, 0.5]),
    )
    gnss = GnssReading(
        1_000_000, np.radians(63.4389), np.radians(10.3985), 0.0,
        np.array([1.0, 0.1, 0.0]), 1.005, 0.0997, 0.05, 0.001, -0.002,
    )  # fmt: skip
    return [*sensor_messages(imu, gnss), actuator_controls_message(1_000_000, 0.4, -0.3)]


def bench_codecs(number: int = 20_000) -> None:
    """us per message: pymavlink pack/parse vs hil_wire encode/decode."""
    packer = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    parser = mavlink.MAVLink(None)
    decoder = HilDecoder()
    print(f"{'message':24s} {'pymav pack':>10s} {'wire enc':>9s} {'pymav parse':>11s} "
          f"{'wire dec':>9s}  [us]")  # fmt: skip
    for msg in _step_messages():
        data = msg.pack(packer)
        if encode(msg, seq=0, system_id=1, component_id=200) != data:
            raise AssertionError(f"{msg.get_type()}: hil_wire bytes differ from pymavlink's")
        t_pack = min(timeit.repeat(lambda m=msg: m.pack(packer), number=number, repeat=3))
        t_enc = min(
            timeit.repeat(
                lambda m=msg: encode(m, seq=0, system_id=1, component_id=200),
                number=number,
                repeat=3,
            )
        )
        t_parse = min(timeit.repeat(lambda d=data: parser.parse_buffer(d), number=number, repeat=3))
        t_dec = min(timeit.repeat(lambda d=data: decoder.decode(d), number=number, repeat=3))
        print(
            f"{msg.get_type():24s} {t_pack / number * 1e6:10.2f} {t_enc / number * 1e6:9.2f} "
            f"{t_parse / number * 1e6:11.2f} {t_dec / number * 1e6:9.2f}"
        )


def bench_sitl(repeat: int, controller: str, plant: str) -> list[float]:
    """Real-time factors of ``repeat`` lockstep SITL runs of the thesis mission."""
    from gcs.sitl import run_sitl

    factors = []
    for k in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            summary = run_sitl(
                MISSION, SCENARIO, controller, Path(tmp) / "out", quiet=True, plant=plant
            )
        rtf = summary["real_time_factor"]
        print(
            f"plant={plant} run {k + 1}: completed={summary['completed']} "
            f"duration={summary['duration_s']} s real_time_factor={rtf:.1f}x"
        )
        factors.append(float(rtf))
    return factors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="SITL runs (3)")
    parser.add_argument("--controller", default="stc", help="course controller (stc)")
    parser.add_argument(
        "--plant", default="udp,internal", help="plant modes, comma-separated (udp,internal)"
    )
    parser.add_argument("--codec-only", action="store_true", help="skip the SITL runs")
    args = parser.parse_args()
    bench_codecs()
    if not args.codec_only:
        medians = {}
        for plant in args.plant.split(","):
            medians[plant] = statistics.median(bench_sitl(args.repeat, args.controller, plant))
        for plant, median in medians.items():
            print(f"median real-time factor, plant={plant}: {median:.1f}x (target >= 200x)")


if __name__ == "__main__":
    main()
