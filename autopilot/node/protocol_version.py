"""The PROTOCOL_VERSION message (id 300), which pymavlink's generated dialects leave out.

QGroundControl asks for it on connect (``MAV_CMD_REQUEST_PROTOCOL_VERSION`` or
``REQUEST_MESSAGE(300)``) to learn that the vehicle speaks MAVLink 2. pymavlink 2.4 skips the
message because minimal.xml marks it work-in-progress, so it is declared here exactly as the
XML defines it (fields ``version``, ``min_version``, ``max_version`` uint16, then
``spec_version_hash`` and ``library_version_hash`` uint8[8]; CRC extra 217) and registered in the
dialect's message map so that received copies parse too.
"""

from __future__ import annotations

import os
import struct

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

MAVLINK_MSG_ID_PROTOCOL_VERSION = 300


class MAVLink_protocol_version_message(mavlink.MAVLink_message):  # noqa: N801 pymavlink naming
    """PROTOCOL_VERSION: version and capability of the MAVLink implementation."""

    id = MAVLINK_MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = [
        "version",
        "min_version",
        "max_version",
        "spec_version_hash",
        "library_version_hash",
    ]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict[str, str] = {}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(
        self,
        version: int,
        min_version: int,
        max_version: int,
        spec_version_hash: list[int] | bytes,
        library_version_hash: list[int] | bytes,
    ) -> None:
        super().__init__(MAVLINK_MSG_ID_PROTOCOL_VERSION, "PROTOCOL_VERSION")
        self._fieldnames = self.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = list(spec_version_hash)
        self.library_version_hash = list(library_version_hash)

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        """Encode with the MAVLink object's identity and sequence."""
        payload = struct.pack(
            "<HHH8B8B",
            self.version,
            self.min_version,
            self.max_version,
            *self.spec_version_hash,
            *self.library_version_hash,
        )
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def _register() -> None:
    mavlink.mavlink_map[MAVLINK_MSG_ID_PROTOCOL_VERSION] = MAVLink_protocol_version_message


_register()


def protocol_version_message() -> MAVLink_protocol_version_message:
    """Our PROTOCOL_VERSION: MAVLink 2.0 (200), supporting 1.0 to 2.0.

    The spec hash is the first 8 bytes of the dialect XML's hash when known; zeros tell the
    client that no hash is claimed.
    """
    return MAVLink_protocol_version_message(200, 100, 200, bytes(8), bytes(8))
