"""Ground-station side of the MAVLink mission protocol: upload, download and clear.

Follows https://mavlink.io/en/services/mission.html: every message that needs an answer
has a timeout (1500 ms default, 250 ms once items flow) and is re-sent (20 times, or for
10 s once items flow, see :data:`GROUND_STATION_TIMING`); a vehicle request is answered
unless it is further ahead than the item after the furthest one requested (a late copy
from an earlier upload: vehicles ask in order from 0); a download re-requests the
expected item when one is lost or out of order and ends with MISSION_ACK ACCEPTED; an
error MISSION_ACK ends the operation with a :class:`MissionTransferError` naming the
MAV_MISSION_RESULT in words (and the vehicle's STATUSTEXT, if one came with it).

States: IDLE -> UPLOADING | DOWNLOADING | CLEARING -> DONE (success or error). One
operation at a time; :meth:`MissionClient.result` gives its outcome. Pure core: messages
and a monotonic clock in, :class:`Outgoing` messages out.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, replace

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import (
    MAV_MISSION_TYPE_ALL,
    MISSION_TYPES,
    MissionItem,
    mission_type_name,
)
from autopilot.vehicle.mission_transfer import (
    Outgoing,
    TransferTiming,
    is_addressed_to,
)

__all__ = [
    "GROUND_STATION_TIMING",
    "ClearDone",
    "DownloadDone",
    "MissionClient",
    "MissionTransferError",
    "UploadDone",
    "describe_mission_result",
]


GROUND_STATION_TIMING = TransferTiming(max_retries=20, item_max_retries=40)
"""The spec's timeouts, and 20 re-sends of MISSION_COUNT, MISSION_REQUEST_LIST and
MISSION_CLEAR_ALL instead of its 5: at 30 % loss each way (and 2 % corrupted) a round trip
fails 53 % of the time, so 6 tries lose 2.2 % of the transfers, 13 tries 0.025 % (one
script of 40 transfers in 100) and 21 tries 2 in a million (the 31.5 s until a silent
vehicle is given up stay below the operations' backstops). Once items flow, 40 re-sends
(10 s) instead of the vehicle's 20: a vehicle answers the last item only after it has
stored the plan (written and synced), which a busy disk can hold up for seconds."""


def describe_mission_result(code: int) -> str:
    """``"MAV_MISSION_UNSUPPORTED (Command is not supported.)"``, from pymavlink's enums."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    if entry is None:
        return f"MAV_MISSION_RESULT {code} (unknown code)"
    return f"{entry.name} ({entry.description.strip()})"


class MissionTransferError(RuntimeError):
    """A mission operation failed: refused by the vehicle, or no answer after all retries.

    Attributes
    ----------
    result_code : int or None
        The vehicle's MAV_MISSION_RESULT, None for a timeout.
    """

    def __init__(self, message: str, result_code: int | None = None) -> None:
        super().__init__(message)
        self.result_code = result_code


@dataclass(frozen=True)
class UploadDone:
    """Upload accepted: ``count`` items of ``mission_type`` are stored on the vehicle."""

    mission_type: int
    count: int


@dataclass(frozen=True)
class DownloadDone:
    """Download complete: the vehicle's items of ``mission_type`` in seq order."""

    mission_type: int
    items: tuple[MissionItem, ...]


@dataclass(frozen=True)
class ClearDone:
    """The vehicle acknowledged clearing ``mission_type`` (255 = all types)."""

    mission_type: int


@dataclass(frozen=True)
class _Idle:
    pass


@dataclass(frozen=True)
class _Uploading:
    mission_type: int
    items: tuple[MissionItem, ...]
    #: Highest seq the vehicle has requested, None before its first request. The vehicle asks
    #: in order, so a lower request that arrives later is a late or duplicated copy: it is
    #: answered, but a timeout re-sends this item, the one a vehicle that has stored the plan
    #: answers with its ACK again (re-sending the lower one would go unanswered).
    furthest: int | None
    deadline_s: float
    retries: int


@dataclass(frozen=True)
class _Downloading:
    mission_type: int
    count: int | None  # None while waiting for MISSION_COUNT
    items: tuple[MissionItem, ...]
    deadline_s: float
    retries: int


@dataclass(frozen=True)
class _Clearing:
    mission_type: int
    deadline_s: float
    retries: int


@dataclass(frozen=True)
class _Done:
    outcome: UploadDone | DownloadDone | ClearDone | None
    error: MissionTransferError | None


_ClientState = _Idle | _Uploading | _Downloading | _Clearing | _Done


class MissionClient:
    """Mission-protocol client of one vehicle.

    Parameters
    ----------
    system_id, component_id : int
        Our identity; the vehicle addresses its requests to it (MAVProxy: 255/230).
    target_system, target_component : int
        The vehicle's autopilot (1/1).
    timing : TransferTiming
        Timeouts and retries (default :data:`GROUND_STATION_TIMING`).

    Examples
    --------
    >>> client = MissionClient(255, 190, 1, 1)
    >>> out = client.start_upload(items, 0, now_s=0.0)  # doctest: +SKIP
    >>> # feed client.handle(msg, now) and client.tick(now) until client.finished
    >>> client.result()  # UploadDone, or raises MissionTransferError  # doctest: +SKIP
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        target_system: int,
        target_component: int,
        *,
        timing: TransferTiming | None = None,
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.target = (target_system, target_component)
        self.timing = timing if timing is not None else GROUND_STATION_TIMING
        self._state: _ClientState = _Idle()
        self._statustext: str | None = None

    # ------------------------------------------------------------------ status
    @property
    def busy(self) -> bool:
        """True while an operation is running."""
        return isinstance(self._state, _Uploading | _Downloading | _Clearing)

    @property
    def finished(self) -> bool:
        """True once the last operation ended (successfully or not)."""
        return isinstance(self._state, _Done)

    def result(self) -> UploadDone | DownloadDone | ClearDone:
        """Outcome of the finished operation.

        Raises
        ------
        MissionTransferError
            The operation failed (vehicle error ACK or timeout).
        RuntimeError
            No operation has finished yet.
        """
        state = self._state
        if not isinstance(state, _Done):
            raise RuntimeError("no mission operation has finished yet")
        if state.error is not None:
            raise state.error
        assert state.outcome is not None
        return state.outcome

    # ------------------------------------------------------------------ start
    def start_upload(
        self, items: Sequence[MissionItem], mission_type: int, now_s: float
    ) -> list[Outgoing]:
        """Begin uploading ``items`` (seq 0..n-1, all of ``mission_type``); n = 0 clears.

        Raises
        ------
        ValueError
            Items out of sequence or of another mission type, or an unknown type.
        RuntimeError
            Another operation is running.
        """
        self._require_idle()
        self._require_type(mission_type)
        items = tuple(items)
        for index, item in enumerate(items):
            if item.seq != index:
                raise ValueError(f"items[{index}] has seq {item.seq}, expected {index}")
            if item.mission_type != mission_type:
                raise ValueError(
                    f"items[{index}] has mission_type {item.mission_type}, expected {mission_type}"
                )
        self._statustext = None
        self._state = _Uploading(
            mission_type, items, None, now_s + self.timing.default_timeout_s, 0
        )
        return [self._count(mission_type, len(items))]

    def start_download(self, mission_type: int, now_s: float) -> list[Outgoing]:
        """Begin downloading the vehicle's plan of ``mission_type``."""
        self._require_idle()
        self._require_type(mission_type)
        self._statustext = None
        self._state = _Downloading(mission_type, None, (), now_s + self.timing.default_timeout_s, 0)
        return [self._request_list(mission_type)]

    def start_clear(self, mission_type: int, now_s: float) -> list[Outgoing]:
        """Begin clearing ``mission_type`` on the vehicle (255 = all three types)."""
        self._require_idle()
        if mission_type != MAV_MISSION_TYPE_ALL:
            self._require_type(mission_type)
        self._statustext = None
        self._state = _Clearing(mission_type, now_s + self.timing.default_timeout_s, 0)
        return [self._clear_all(mission_type)]

    # ------------------------------------------------------------------ events
    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[Outgoing]:
        """Process one received message (others than the vehicle's are ignored).

        Parameters
        ----------
        msg : pymavlink message
            As received (its header names the sender).
        now_s : float
            Monotonic clock [s].
        """
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return []
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            if self.busy:
                self._statustext = msg.text
            return []
        if not is_addressed_to(msg, self.system_id, self.component_id):
            return []
        state = self._state
        mission_type = getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)
        if isinstance(state, _Uploading) and mission_type == state.mission_type:
            return self._handle_upload(state, kind, msg, now_s)
        if isinstance(state, _Downloading) and mission_type == state.mission_type:
            return self._handle_download(state, kind, msg, now_s)
        if (
            isinstance(state, _Clearing)
            and kind == "MISSION_ACK"
            and mission_type == state.mission_type
        ):
            self._finish_ack(msg.type, ClearDone(state.mission_type), "clear")
        return []

    def tick(self, now_s: float) -> list[Outgoing]:
        """Re-send what is overdue; give up after the last retry."""
        state = self._state
        if not isinstance(state, _Uploading | _Downloading | _Clearing):
            return []
        if now_s < state.deadline_s:
            return []
        flowing = (isinstance(state, _Uploading) and state.furthest is not None) or (
            isinstance(state, _Downloading) and state.count is not None
        )
        if state.retries >= self.timing.retries(item=flowing):
            what = self._describe(state)
            self._fail(
                MissionTransferError(
                    f"{what}: no answer from vehicle {self.target[0]}/{self.target[1]} after "
                    f"{state.retries} retries"
                )
            )
            return []
        if isinstance(state, _Uploading):
            if state.furthest is None:
                out = self._count(state.mission_type, len(state.items))
                wait = self.timing.default_timeout_s
            else:
                # The vehicle's next request was lost: re-send the furthest item asked for (spec).
                out = self._item(state.items[state.furthest])
                wait = self.timing.item_timeout_s
        elif isinstance(state, _Downloading):
            if state.count is None:
                out = self._request_list(state.mission_type)
                wait = self.timing.default_timeout_s
            else:
                out = self._request(state.mission_type, len(state.items))
                wait = self.timing.item_timeout_s
        else:
            out = self._clear_all(state.mission_type)
            wait = self.timing.default_timeout_s
        self._state = replace(state, retries=state.retries + 1, deadline_s=now_s + wait)
        return [out]

    # ------------------------------------------------------------------ upload
    def _handle_upload(
        self, state: _Uploading, kind: str, msg: mavlink.MAVLink_message, now_s: float
    ) -> list[Outgoing]:
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = msg.seq
            furthest = -1 if state.furthest is None else state.furthest
            if seq > furthest + 1:
                # A vehicle asks from seq 0 in order, for the next item only once it has the
                # one before: a request further ahead is a late copy from an earlier upload.
                return []
            if seq >= len(state.items):
                self._fail(
                    MissionTransferError(
                        f"{self._describe(state)}: vehicle requested seq {seq} of "
                        f"{len(state.items)} items"
                    )
                )
                return []
            self._state = replace(
                state,
                furthest=max(furthest, seq),
                retries=0,
                deadline_s=now_s + self.timing.item_timeout_s,
            )
            return [self._item(state.items[seq])]
        if kind == "MISSION_ACK":
            result = msg.type
            complete = state.furthest == len(state.items) - 1
            if result == mavlink.MAV_MISSION_ACCEPTED and not complete:
                return []  # a stale ACK of an earlier transfer, not ours
            self._finish_ack(result, UploadDone(state.mission_type, len(state.items)), "upload")
        return []

    # ------------------------------------------------------------------ download
    def _handle_download(
        self, state: _Downloading, kind: str, msg: mavlink.MAVLink_message, now_s: float
    ) -> list[Outgoing]:
        if kind == "MISSION_COUNT":
            if state.count is not None:
                return []  # answer to a re-sent REQUEST_LIST: already counting
            if msg.count == 0:
                self._state = _Done(DownloadDone(state.mission_type, ()), None)
                return [self._ack(state.mission_type, mavlink.MAV_MISSION_ACCEPTED)]
            self._state = replace(
                state,
                count=msg.count,
                retries=0,
                deadline_s=now_s + self.timing.item_timeout_s,
            )
            return [self._request(state.mission_type, 0)]
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and state.count is not None:
            expected = len(state.items)
            if msg.seq != expected:
                self._state = replace(state, deadline_s=now_s + self.timing.item_timeout_s)
                return [self._request(state.mission_type, expected)]
            items = (*state.items, MissionItem.from_message(msg))
            if len(items) == state.count:
                self._state = _Done(DownloadDone(state.mission_type, items), None)
                return [self._ack(state.mission_type, mavlink.MAV_MISSION_ACCEPTED)]
            self._state = replace(
                state, items=items, retries=0, deadline_s=now_s + self.timing.item_timeout_s
            )
            return [self._request(state.mission_type, len(items))]
        if kind == "MISSION_ACK" and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self._finish_ack(msg.type, None, "download")
        return []

    # ------------------------------------------------------------------ helpers
    def _finish_ack(
        self,
        result: int,
        outcome: UploadDone | DownloadDone | ClearDone | None,
        operation: str,
    ) -> None:
        if result == mavlink.MAV_MISSION_ACCEPTED and outcome is not None:
            self._state = _Done(outcome, None)
            return
        state = self._state
        what = self._describe(state) if not isinstance(state, _Idle | _Done) else operation
        verb = "rejected the mission" if operation == "upload" else f"refused the {operation}"
        text = f"{what}: vehicle {verb}: {describe_mission_result(result)}"
        if self._statustext:
            text += f" - vehicle says: {self._statustext}"
        self._fail(MissionTransferError(text, result_code=result))

    def _fail(self, error: MissionTransferError) -> None:
        self._state = _Done(None, error)

    @staticmethod
    def _describe(state: _Uploading | _Downloading | _Clearing) -> str:
        name = mission_type_name(state.mission_type)
        if isinstance(state, _Uploading):
            return f"upload of {len(state.items)} {name} items"
        if isinstance(state, _Downloading):
            return f"download of {name}"
        return f"clear of {name}"

    def _require_idle(self) -> None:
        if self.busy:
            raise RuntimeError(f"a mission operation is running: {self._describe(self._state)}")  # type: ignore[arg-type]

    @staticmethod
    def _require_type(mission_type: int) -> None:
        if mission_type not in MISSION_TYPES:
            raise ValueError(f"mission_type must be one of {MISSION_TYPES}, got {mission_type}")

    def _out(self, msg: mavlink.MAVLink_message) -> Outgoing:
        return Outgoing(msg, self.target)

    def _count(self, mission_type: int, count: int) -> Outgoing:
        return self._out(mavlink.MAVLink_mission_count_message(*self.target, count, mission_type))

    def _request_list(self, mission_type: int) -> Outgoing:
        return self._out(mavlink.MAVLink_mission_request_list_message(*self.target, mission_type))

    def _request(self, mission_type: int, seq: int) -> Outgoing:
        return self._out(
            mavlink.MAVLink_mission_request_int_message(*self.target, seq, mission_type)
        )

    def _clear_all(self, mission_type: int) -> Outgoing:
        return self._out(mavlink.MAVLink_mission_clear_all_message(*self.target, mission_type))

    def _ack(self, mission_type: int, result: int) -> Outgoing:
        return self._out(mavlink.MAVLink_mission_ack_message(*self.target, result, mission_type))

    def _item(self, item: MissionItem) -> Outgoing:
        return self._out(item.to_message(*self.target))
