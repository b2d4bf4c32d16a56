"""Vehicle side of the MAVLink parameter protocol, as a pure core.

Implements https://mavlink.io/en/services/parameter.html for the vehicle's
:class:`~autopilot.vehicle.parameters.ParameterTable`:

- PARAM_REQUEST_LIST: one PARAM_VALUE per parameter, ``param_index`` 0..N-1 and
  ``param_count`` N, all returned at once (the node shell paces them on the link).
- PARAM_REQUEST_READ: by ``param_index`` when it is >= 0, by ``param_id`` when it is -1.
  An unknown name or index gets no PARAM_VALUE (as the spec says) but a
  :class:`ParameterUnknown` event for the log.
- PARAM_SET: the value is validated; on success it is stored and the new value broadcast,
  on refusal the unchanged current value is broadcast all the same (that is how clients
  learn that the set failed) and a :class:`ParameterRefused` event carries the reason for a
  STATUSTEXT.

Encoding: the vehicle's HEARTBEAT says MAV_AUTOPILOT_ARDUPILOTMEGA, so integer parameters
are C-cast into the float32 ``param_value`` (2 -> 2.0), as ArduPilot does; MAVSDK reads
``param_type`` first. REAL32 values are stored rounded to float32, so the echo of a
PARAM_SET is bit-equal to the value sent. ``param_id`` is char[16], not NUL-terminated
when 16 characters long; pymavlink pads shorter names.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.outgoing import Address, Outgoing
from autopilot.vehicle.parameters import ParameterError, ParameterTable

__all__ = [
    "Outgoing",
    "ParameterChanged",
    "ParameterEvent",
    "ParameterProtocol",
    "ParameterRefused",
    "ParameterUnknown",
    "decode_param_id",
]


@dataclass(frozen=True)
class ParameterChanged:
    """A PARAM_SET changed a value; reconfigure and persist from ``table``.

    ``old_value`` and ``new_value`` are as stored (int for integer types, float32-exact
    float for REAL32); ``requester`` is (system, component) of the sender.
    """

    name: str
    old_value: float | int
    new_value: float | int
    table: ParameterTable
    requester: Address


@dataclass(frozen=True)
class ParameterRefused:
    """A PARAM_SET was refused; ``reason`` is fit for a STATUSTEXT (names expected/actual).

    ``name`` is the declared name for a known parameter, else the name as received.
    ``current_value`` is None only when the name is not declared.
    """

    name: str
    requested_value: float
    current_value: float | int | None
    reason: str
    requester: Address


@dataclass(frozen=True)
class ParameterUnknown:
    """A PARAM_REQUEST_READ named a parameter or index that does not exist (no reply sent)."""

    name: str | None
    index: int | None
    reason: str
    requester: Address


ParameterEvent = ParameterChanged | ParameterRefused | ParameterUnknown


def decode_param_id(raw: str | bytes) -> str:
    """The parameter name in a MAVLink ``param_id`` field.

    Parameters
    ----------
    raw : str or bytes
        The field as pymavlink delivers it: up to 16 characters, NUL-padded when shorter,
        without a terminator when exactly 16 long.

    Returns
    -------
    str
        The name up to the first NUL.
    """
    if isinstance(raw, bytes | bytearray):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


def _encode_param_id(name: str) -> bytes:
    # pymavlink packs "16s": shorter names are NUL-padded, 16-character names are sent whole
    return name.encode("ascii")


class ParameterProtocol:
    """Answers the parameter messages a ground station sends to this vehicle.

    Parameters
    ----------
    table : ParameterTable
        The initial values (usually restored from the state directory).
    system_id : int
        This vehicle's MAVLink system id, 1..255; requests for other systems are ignored.
    component_id : int
        This component's id (1 = MAV_COMP_ID_AUTOPILOT1); requests targeting another
        component (other than 0, "all") are ignored.
    on_event : callable or None
        Called synchronously with every :data:`ParameterEvent` (changed, refused,
        unknown) from inside :meth:`handle`, so the vehicle can reconfigure its
        controllers, persist the table and send a STATUSTEXT.
    """

    def __init__(
        self,
        table: ParameterTable,
        *,
        system_id: int,
        component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        on_event: Callable[[ParameterEvent], None] | None = None,
    ) -> None:
        if not isinstance(table, ParameterTable):
            raise TypeError(f"table: expected ParameterTable, got {type(table).__name__}")
        if not 1 <= system_id <= 255:
            raise ValueError(f"system_id: expected 1..255, got {system_id}")
        if not 1 <= component_id <= 255:
            raise ValueError(f"component_id: expected 1..255, got {component_id}")
        self._table = table
        self._system_id = system_id
        self._component_id = component_id
        self._on_event = on_event

    @property
    def table(self) -> ParameterTable:
        """The current parameter values."""
        return self._table

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[Outgoing]:
        """Answer one received message.

        Parameters
        ----------
        msg : pymavlink MAVLink_message
            A received message with its header (``get_srcSystem()``); messages other than
            PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET, and those addressed to
            another system or component, are ignored.
        now_s : float
            Vehicle time [s]; the protocol keeps no timers, it is accepted for the common
            core interface.

        Returns
        -------
        list of Outgoing
            The PARAM_VALUE messages to send, in order.
        """
        del now_s  # no timers: pacing the list is the shell's job
        kind = msg.get_type()
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return []
        if not self._is_for_us(msg):
            return []
        requester: Address = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "PARAM_REQUEST_LIST":
            return [
                Outgoing(self._param_value(index), requester) for index in range(len(self._table))
            ]
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg, requester)
        return self._set(msg, requester)

    def _is_for_us(self, msg: mavlink.MAVLink_message) -> bool:
        return msg.target_system in (0, self._system_id) and msg.target_component in (
            0,
            self._component_id,
        )

    def _param_value(self, index: int) -> mavlink.MAVLink_param_value_message:
        spec = self._table.specs[index]
        # C-cast encoding: an integer parameter's value is the float of the integer
        value = float(self._table.get(spec.name))
        return mavlink.MAVLink_param_value_message(
            _encode_param_id(spec.name),
            value,
            int(spec.mav_type),
            len(self._table),
            index,
        )

    def _emit(self, event: ParameterEvent) -> None:
        if self._on_event is not None:
            self._on_event(event)

    def _read(self, msg: mavlink.MAVLink_message, requester: Address) -> list[Outgoing]:
        index = int(msg.param_index)
        if index >= 0:
            if index >= len(self._table):
                self._emit(
                    ParameterUnknown(
                        None,
                        index,
                        f"PARAM_REQUEST_READ: expected param_index 0..{len(self._table) - 1}"
                        f" or -1, got {index}",
                        requester,
                    )
                )
                return []
            return [Outgoing(self._param_value(index), requester)]
        name = decode_param_id(msg.param_id)
        if index != -1 or name not in self._table:
            reason = (
                f"PARAM_REQUEST_READ: expected param_index >= -1, got {index}"
                if index != -1
                else f"PARAM_REQUEST_READ: unknown parameter {name!r}"
            )
            self._emit(ParameterUnknown(name, None if index == -1 else index, reason, requester))
            return []
        return [Outgoing(self._param_value(self._table.index_of(name)), requester)]

    def _set(self, msg: mavlink.MAVLink_message, requester: Address) -> list[Outgoing]:
        name = decode_param_id(msg.param_id)
        requested = float(msg.param_value)
        if name not in self._table:
            # nothing to broadcast: there is no current value of an undeclared parameter
            self._emit(
                ParameterRefused(
                    name,
                    requested,
                    None,
                    f"PARAM_SET: unknown parameter {name!r}",
                    requester,
                )
            )
            return []
        old_value = self._table.get(name)
        try:
            # param_type is not trusted: the declared type decides how the float is read
            table = self._table.set(name, requested)
        except ParameterError as error:
            self._emit(ParameterRefused(name, requested, old_value, str(error), requester))
            return [Outgoing(self._param_value(self._table.index_of(name)), None)]
        self._table = table
        new_value = table.get(name)
        if new_value != old_value:
            self._emit(ParameterChanged(name, old_value, new_value, table, requester))
        return [Outgoing(self._param_value(table.index_of(name)), None)]
