"""Ground-station side of the MAVLink parameter protocol, as a pure core.

The three operations of a GCS's ``param`` command
(https://mavlink.io/en/services/parameter.html), each an explicit state machine driven by
received messages and by :meth:`ParameterClient.tick` with the time passed in:

- ``list``: PARAM_REQUEST_LIST, collect PARAM_VALUE until every index 0..count-1 has
  arrived; after ``retry_interval_s`` without a new value, re-request the missing indices
  one by one with PARAM_REQUEST_READ (or the whole list again if nothing arrived yet).
  Each silent interval costs one of ``list_retries``; any progress restores them.
- ``get NAME``: PARAM_REQUEST_READ by name (param_index -1), re-sent every
  ``retry_interval_s`` up to ``retries`` times (12 at 1 s; MAVProxy: 3 at 1 s).
- ``set NAME VALUE``: PARAM_SET, re-sent likewise until the PARAM_VALUE echo arrives; an
  echo with a different value means the vehicle refused and reports its current value. If
  the parameter's type is not known yet (no list or get before), it is read first.

Values use C-cast encoding (the vehicle declares MAV_AUTOPILOT_ARDUPILOTMEGA): an integer
parameter's value is the float of the integer. Only one operation runs at a time.

Over a real link a late answer to an earlier read or set (a duplicated PARAM_SET echoed
twice, say) can arrive after PARAM_SET was sent, carrying the old value, which is what a
refusal looks like (MAVProxy takes it for one). So a set is refused only on the second
echo with a different value: the first makes the client send PARAM_SET again at once.
"""

from __future__ import annotations

import enum
import math
import os
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "ClientStep",
    "Operation",
    "Outcome",
    "ParamValue",
    "ParameterClient",
    "ParameterClientError",
    "ParameterResult",
]

_NAME_MAX_LEN = 16
_UNKNOWN_INDEX = 65535  # param_index of a PARAM_VALUE that does not say its index (-1)
_INTEGER_TYPES = frozenset(
    {
        mavlink.MAV_PARAM_TYPE_UINT8,
        mavlink.MAV_PARAM_TYPE_INT8,
        mavlink.MAV_PARAM_TYPE_UINT16,
        mavlink.MAV_PARAM_TYPE_INT16,
        mavlink.MAV_PARAM_TYPE_UINT32,
        mavlink.MAV_PARAM_TYPE_INT32,
    }
)


class ParameterClientError(ValueError):
    """An operation cannot be started (busy, bad name, value not encodable)."""


class Operation(enum.Enum):
    """The kind of parameter operation."""

    LIST = "list"
    GET = "get"
    SET = "set"


class Outcome(enum.Enum):
    """How an operation ended."""

    DONE = "done"
    """Completed: list complete, value read, or value set and echoed."""
    REFUSED = "refused"
    """The vehicle echoed a different value for a set: it refused the new value."""
    TIMEOUT = "timeout"
    """No answer after every retry."""
    FAILED = "failed"
    """The vehicle broke the protocol (for example param_count changed during a list)."""


@dataclass(frozen=True)
class ParamValue:
    """One parameter as the vehicle reported it in PARAM_VALUE.

    Attributes
    ----------
    name : str
        param_id.
    value : int or float
        Decoded value: an int for integer types (C-cast), else the float32 value.
    mav_type : int
        MAV_PARAM_TYPE.
    index : int
        param_index, or 65535 if the vehicle did not say.
    count : int
        param_count, the vehicle's total number of parameters.
    """

    name: str
    value: int | float
    mav_type: int
    index: int
    count: int


@dataclass(frozen=True)
class ParameterResult:
    """The end of an operation.

    Attributes
    ----------
    operation : Operation
    outcome : Outcome
    name : str or None
        The parameter of a get or set; None for a list.
    value : ParamValue or None
        get: the value read; set: the vehicle's value after the set (the new one if DONE,
        the unchanged current one if REFUSED); None on TIMEOUT/FAILED or for a list.
    values : Mapping[str, ParamValue]
        list: every parameter by name, in index order (empty otherwise).
    reason : str
        Human-readable explanation ("" when DONE).
    """

    operation: Operation
    outcome: Outcome
    name: str | None
    value: ParamValue | None
    values: Mapping[str, ParamValue]
    reason: str


@dataclass(frozen=True)
class ClientStep:
    """What the client wants sent now, and the operation's result if it just ended.

    Attributes
    ----------
    send : tuple of pymavlink MAVLink_message
        Messages for the vehicle, in order (they carry target_system/target_component).
    finished : ParameterResult or None
        Set exactly once per operation, on the step where it ended.
    """

    send: tuple[mavlink.MAVLink_message, ...] = ()
    finished: ParameterResult | None = None


def _float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _decode_name(raw: str | bytes) -> str:
    if isinstance(raw, bytes | bytearray):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


def _decode_value(param_value: float, mav_type: int) -> int | float:
    # C-cast encoding: an integer parameter arrives as the float of the integer
    if mav_type in _INTEGER_TYPES and math.isfinite(param_value) and param_value.is_integer():
        return int(param_value)
    return param_value


class _State(enum.Enum):
    IDLE = "idle"
    LISTING = "listing"
    READING = "reading"  # get, or a set fetching the parameter type first
    SETTING = "setting"


@dataclass
class _Transfer:
    """The running operation (mutable, private to the client)."""

    operation: Operation
    name: str | None = None
    requested: float | None = None
    mav_type: int | None = None
    count: int | None = None
    received: dict[int, ParamValue] = field(default_factory=dict)
    retries_left: int = 0
    deadline_s: float = 0.0
    mismatched_echoes: int = 0


class ParameterClient:
    """Parameter list/get/set towards one vehicle.

    Parameters
    ----------
    target_system : int
        The vehicle's system id, 1..255; PARAM_VALUE from other systems is ignored.
    target_component : int
        The vehicle's component id (1 = autopilot).
    retry_interval_s : float
        Time without an answer before a request is re-sent [s], > 0 (MAVProxy: 1 s).
    retries : int
        Get and set: re-sends after the first request before giving up, >= 0 (MAVProxy: 3;
        12 here: at 30 % loss each way and 2 % corrupted, where 53 % of the round trips
        fail, 4 tries lose 8 sets in 100 and 13 tries 2.5 in 10,000).
    list_retries : int
        List: silent intervals (no new value) tolerated before giving up, >= 0. More than
        for a get because the last missing value of a long list is as likely to be lost
        as any other, and a GCS cannot use the vehicle before the list is complete: 21
        tries lose 2 in a million of the values still missing at the end, 11 tries 1 in 1000.
    """

    def __init__(
        self,
        *,
        target_system: int = 1,
        target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        retry_interval_s: float = 1.0,
        retries: int = 12,
        list_retries: int = 20,
    ) -> None:
        if not 1 <= target_system <= 255:
            raise ParameterClientError(f"target_system: expected 1..255, got {target_system}")
        if not 0 <= target_component <= 255:
            raise ParameterClientError(f"target_component: expected 0..255, got {target_component}")
        if not (math.isfinite(retry_interval_s) and retry_interval_s > 0.0):
            raise ParameterClientError(
                f"retry_interval_s: expected a finite value > 0 s, got {retry_interval_s}"
            )
        for label, count in (("retries", retries), ("list_retries", list_retries)):
            if isinstance(count, bool) or not isinstance(count, int) or count < 0:
                raise ParameterClientError(f"{label}: expected an integer >= 0, got {count!r}")
        self._target_system = target_system
        self._target_component = target_component
        self._retry_interval_s = retry_interval_s
        self._retries = retries
        self._list_retries = list_retries
        self._state = _State.IDLE
        self._transfer: _Transfer | None = None
        self._cache: dict[str, ParamValue] = {}

    # -- inspection ----------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        """True while an operation runs."""
        return self._state is not _State.IDLE

    @property
    def known(self) -> Mapping[str, ParamValue]:
        """Every parameter value heard from the vehicle so far, by name (read-only view)."""
        return MappingProxyType(self._cache)

    # -- starting operations -------------------------------------------------------------

    def start_list(self, now_s: float) -> ClientStep:
        """Begin downloading the whole parameter list at time ``now_s`` [s]."""
        self._require_idle()
        self._transfer = _Transfer(Operation.LIST, retries_left=self._list_retries)
        self._state = _State.LISTING
        return self._send(self._request_list(), now_s)

    def start_get(self, name: str, now_s: float) -> ClientStep:
        """Begin reading ``name`` (PARAM_REQUEST_READ by name) at time ``now_s`` [s]."""
        self._require_idle()
        self._check_name(name)
        self._transfer = _Transfer(Operation.GET, name=name, retries_left=self._retries)
        self._state = _State.READING
        return self._send(self._request_read(name), now_s)

    def start_set(self, name: str, value: float, now_s: float) -> ClientStep:
        """Begin setting ``name`` to ``value`` at time ``now_s`` [s].

        Parameters
        ----------
        name : str
            Parameter name, 1..16 characters.
        value : float
            New value in the parameter's unit; finite; integral for integer parameters.

        Raises
        ------
        ParameterClientError
            Busy, a bad name, a non-finite value, or a non-integer for a parameter known to
            be an integer type (nothing is sent then).
        """
        self._require_idle()
        self._check_name(name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterClientError(
                f"param set {name}: expected a number, got {type(value).__name__}"
            )
        if not math.isfinite(value):
            raise ParameterClientError(f"param set {name}: expected a finite value, got {value}")
        transfer = _Transfer(
            Operation.SET, name=name, requested=float(value), retries_left=self._retries
        )
        self._transfer = transfer
        known = self._cache.get(name)
        if known is None:
            # PARAM_SET must carry the type: learn it first
            self._state = _State.READING
            return self._send(self._request_read(name), now_s)
        self._check_encodable(name, float(value), known.mav_type)
        transfer.mav_type = known.mav_type
        self._state = _State.SETTING
        return self._send(self._param_set(), now_s)

    # -- driving ---------------------------------------------------------------------------

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> ClientStep:
        """Take one received message (only PARAM_VALUE from the target matters)."""
        if msg.get_type() != "PARAM_VALUE":
            return ClientStep()
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (
            self._target_system,
            self._target_component,
        ):
            return ClientStep()
        value = ParamValue(
            name=_decode_name(msg.param_id),
            value=_decode_value(float(msg.param_value), int(msg.param_type)),
            mav_type=int(msg.param_type),
            index=int(msg.param_index),
            count=int(msg.param_count),
        )
        self._cache[value.name] = value
        transfer = self._transfer
        if transfer is None:
            return ClientStep()
        if self._state is _State.LISTING:
            return self._on_list_value(transfer, value, now_s)
        if value.name != transfer.name:
            return ClientStep()
        if self._state is _State.READING:
            if transfer.operation is Operation.GET:
                return self._finish(Outcome.DONE, value=value)
            try:
                self._check_encodable(value.name, transfer.requested, value.mav_type)
            except ParameterClientError as error:
                return self._finish(Outcome.REFUSED, value=value, reason=str(error))
            transfer.mav_type = value.mav_type
            transfer.retries_left = self._retries
            self._state = _State.SETTING
            return self._send(self._param_set(), now_s)
        # SETTING: the echo decides
        if float(msg.param_value) == self._wire_value(transfer):
            return self._finish(Outcome.DONE, value=value)
        transfer.mismatched_echoes += 1
        if transfer.mismatched_echoes == 1:
            return self._send(self._param_set(), now_s)  # stale, or a refusal: ask again
        return self._finish(
            Outcome.REFUSED,
            value=value,
            reason=(
                f"vehicle refused {value.name} = {transfer.requested:g};"
                f" its value is {value.value:g}"
            ),
        )

    def tick(self, now_s: float) -> ClientStep:
        """Advance the timers to ``now_s`` [s]: re-send or give up."""
        transfer = self._transfer
        if transfer is None or now_s < transfer.deadline_s:
            return ClientStep()
        if transfer.retries_left <= 0:
            return self._finish(Outcome.TIMEOUT, reason=self._timeout_reason(transfer))
        transfer.retries_left -= 1
        if self._state is _State.LISTING:
            if transfer.count is None:
                return self._send(self._request_list(), now_s)
            missing = [i for i in range(transfer.count) if i not in transfer.received]
            return self._send(tuple(self._request_index(i) for i in missing), now_s)
        if self._state is _State.READING:
            return self._send(self._request_read(transfer.name), now_s)
        return self._send(self._param_set(), now_s)

    # -- internals -------------------------------------------------------------------------

    def _on_list_value(self, transfer: _Transfer, value: ParamValue, now_s: float) -> ClientStep:
        if transfer.count is None:
            transfer.count = value.count
        elif value.count != transfer.count:
            return self._finish(
                Outcome.FAILED,
                reason=f"param_count changed during the list: expected {transfer.count},"
                f" got {value.count}",
            )
        if value.index == _UNKNOWN_INDEX or value.index >= transfer.count:
            return ClientStep()
        if value.index not in transfer.received:
            transfer.received[value.index] = value
            # progress restores the retries; the gap timer restarts on every new value
            transfer.retries_left = self._list_retries
            transfer.deadline_s = now_s + self._retry_interval_s
        if len(transfer.received) == transfer.count:
            ordered = {
                transfer.received[i].name: transfer.received[i] for i in range(transfer.count)
            }
            return self._finish(Outcome.DONE, values=ordered)
        return ClientStep()

    def _timeout_reason(self, transfer: _Transfer) -> str:
        tries = self._retries + 1
        if transfer.operation is Operation.LIST:
            tries = self._list_retries + 1
            if transfer.count is None:
                return f"no PARAM_VALUE after {tries} PARAM_REQUEST_LIST"
            missing = transfer.count - len(transfer.received)
            return f"{missing} of {transfer.count} parameters still missing after {tries} tries"
        if self._state is _State.READING:
            return f"no PARAM_VALUE for {transfer.name} after {tries} PARAM_REQUEST_READ"
        return f"no PARAM_VALUE echo for {transfer.name} after {tries} PARAM_SET"

    def _finish(
        self,
        outcome: Outcome,
        *,
        value: ParamValue | None = None,
        values: Mapping[str, ParamValue] | None = None,
        reason: str = "",
    ) -> ClientStep:
        transfer = self._transfer
        assert transfer is not None  # only called while an operation runs
        result = ParameterResult(
            operation=transfer.operation,
            outcome=outcome,
            name=transfer.name,
            value=value,
            values=MappingProxyType(dict(values or {})),
            reason=reason,
        )
        self._transfer = None
        self._state = _State.IDLE
        return ClientStep(finished=result)

    def _send(
        self,
        messages: mavlink.MAVLink_message | tuple[mavlink.MAVLink_message, ...],
        now_s: float,
    ) -> ClientStep:
        assert self._transfer is not None
        self._transfer.deadline_s = now_s + self._retry_interval_s
        if isinstance(messages, tuple):
            return ClientStep(send=messages)
        return ClientStep(send=(messages,))

    def _require_idle(self) -> None:
        if self.busy:
            assert self._transfer is not None
            raise ParameterClientError(
                f"parameter client: expected idle, busy with {self._transfer.operation.value}"
            )

    @staticmethod
    def _check_name(name: str) -> None:
        if not isinstance(name, str) or not 1 <= len(name) <= _NAME_MAX_LEN:
            raise ParameterClientError(
                f"parameter name: expected 1..{_NAME_MAX_LEN} characters, got {name!r}"
            )
        if not name.isascii():
            raise ParameterClientError(f"parameter name: expected ASCII, got {name!r}")

    @staticmethod
    def _check_encodable(name: str, value: float | None, mav_type: int) -> None:
        if value is not None and mav_type in _INTEGER_TYPES and not float(value).is_integer():
            raise ParameterClientError(
                f"param set {name}: expected an integer (MAV_PARAM_TYPE {mav_type}), got {value:g}"
            )

    @staticmethod
    def _wire_value(transfer: _Transfer) -> float:
        assert transfer.requested is not None
        return _float32(transfer.requested)

    def _request_list(self) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_param_request_list_message(
            self._target_system, self._target_component
        )

    def _request_read(self, name: str | None) -> mavlink.MAVLink_message:
        assert name is not None
        return mavlink.MAVLink_param_request_read_message(
            self._target_system, self._target_component, name.encode("ascii"), -1
        )

    def _request_index(self, index: int) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_param_request_read_message(
            self._target_system, self._target_component, b"", index
        )

    def _param_set(self) -> mavlink.MAVLink_message:
        transfer = self._transfer
        assert transfer is not None and transfer.name is not None
        assert transfer.mav_type is not None
        return mavlink.MAVLink_param_set_message(
            self._target_system,
            self._target_component,
            transfer.name.encode("ascii"),
            self._wire_value(transfer),
            transfer.mav_type,
        )
