"""Vehicle side of the MAVLink mission protocol, as one explicit state machine.

Follows https://mavlink.io/en/services/mission.html (upload, download, clear; timeouts
1500 ms default / 250 ms per item, retries as in :class:`TransferTiming`; an error ACK
cancels and the old plan stays)
and what MAVProxy, MAVSDK and QGroundControl were seen to need
(docs/mavlink_interop.md): requests are MISSION_REQUEST_INT addressed to the
sender's sysid/compid with mission_type echoed, legacy MISSION_REQUEST/MISSION_ITEM are
accepted, and a download does not wait for the final MISSION_ACK (MAVProxy sends none).

States (all transitions are in :meth:`MissionTransfer.handle` and :meth:`MissionTransfer.tick`)::

    IDLE --COUNT(n>0)--> RECEIVING --last item, valid--> IDLE (plan swapped, ACK ACCEPTED)
                                   --last item, invalid--> IDLE (old plan, ACK <error>)
                                   --item_max_retries re-requests timed out--> IDLE (ACK CANCELLED)
                                   --error ACK from partner--> IDLE (partner cancelled)
    IDLE --REQUEST_LIST(n>0)--> SENDING --last item sent / ACK / idle timeout--> IDLE

While RECEIVING, other senders get MISSION_ACK DENIED; a new COUNT, REQUEST_LIST or
CLEAR_ALL from the partner itself supersedes the upload (the partner gave it up). Item
requests are answered in every state from the stored plan, so late re-requests after a
download (or a download by a second ground station during an upload) still work.

The core is pure: the shell passes each received message and a monotonic clock value,
and sends the returned :class:`Outgoing` messages.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import (
    MAV_MISSION_TYPE_ALL,
    MISSION_TYPES,
    MissionItem,
    MissionLimits,
    MissionPlan,
    MissionRejected,
)
from autopilot.vehicle.outgoing import Outgoing

__all__ = [
    "HANDLED_MESSAGE_TYPES",
    "Idle",
    "MissionTransfer",
    "Outgoing",
    "Receiving",
    "Sending",
    "TransferTiming",
    "is_addressed_to",
]

#: Message types :meth:`MissionTransfer.handle` acts on (everything else is ignored).
HANDLED_MESSAGE_TYPES = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ACK",
        "MISSION_CLEAR_ALL",
    }
)

_STATUSTEXT_LEN = 50


@dataclass(frozen=True)
class TransferTiming:
    """Timeouts and retries of the mission protocol.

    Parameters
    ----------
    default_timeout_s : float
        Wait for a reply to a non-item message (MISSION_COUNT, MISSION_REQUEST_LIST,
        MISSION_CLEAR_ALL) [s], > 0. Default 1.5 (spec).
    item_timeout_s : float
        Wait for an item (the first after MISSION_COUNT too: the vehicle waits for a
        MISSION_ITEM_INT it requested) or for the next request once items flow [s], > 0.
        Default 0.25 (spec).
    max_retries : int
        Re-sends of a non-item message before the operation is given up, >= 0. Default 5
        (spec).
    item_max_retries : int
        Re-sends of an item request, the first item's too, >= 0. Default 20, i.e. 5 s of
        silence, which is what PX4 does (re-request every 250 ms until its 5 s protocol
        timeout): 5 retries of 250 ms give up after 1.5 s, which loses about 3 % of 20-item
        uploads at 30 % packet loss.
    """

    default_timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    max_retries: int = 5
    item_max_retries: int = 20

    def __post_init__(self) -> None:
        for name in ("default_timeout_s", "item_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TransferTiming.{name} must be finite and > 0, got {value}")
        for name in ("max_retries", "item_max_retries"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ValueError(f"TransferTiming.{name} must be an int >= 0, got {value!r}")

    def timeout_s(self, *, item: bool) -> float:
        """Timeout before a re-send [s]: item_timeout_s while items flow, else the default."""
        return self.item_timeout_s if item else self.default_timeout_s

    def retries(self, *, item: bool) -> int:
        """Re-sends allowed before giving up: item_max_retries while items flow."""
        return self.item_max_retries if item else self.max_retries

    @property
    def download_idle_timeout_s(self) -> float:
        """How long a download with no request from its partner stays open [s]."""
        return self.default_timeout_s * (self.max_retries + 1)


def is_addressed_to(msg: mavlink.MAVLink_message, system_id: int, component_id: int) -> bool:
    """True if ``msg`` targets (system_id, component_id); 0 in a target field is broadcast."""
    target_system = getattr(msg, "target_system", 0)
    target_component = getattr(msg, "target_component", 0)
    return target_system in (0, system_id) and target_component in (0, component_id)


# ---------------------------------------------------------------------------- states
@dataclass(frozen=True)
class Idle:
    """No transfer. ``last_upload`` remembers the last finished upload's ACK so that a
    re-sent last item (our ACK was lost) is answered with the same ACK again:
    (partner, mission_type, count, result)."""

    last_upload: tuple[tuple[int, int], int, int, int] | None = None


@dataclass(frozen=True)
class Receiving:
    """Upload in progress from ``partner``: waiting for item ``next_seq`` of ``count``."""

    mission_type: int
    count: int
    next_seq: int
    partner: tuple[int, int]
    deadline_s: float
    retries: int
    items: tuple[MissionItem, ...] = ()


@dataclass(frozen=True)
class Sending:
    """Download in progress to ``partner`` of the plan snapshot ``plan``."""

    mission_type: int
    partner: tuple[int, int]
    plan: MissionPlan
    deadline_s: float


TransferState = Idle | Receiving | Sending


class MissionTransfer:
    """The vehicle's mission store and its mission-protocol state machine.

    Parameters
    ----------
    system_id, component_id : int
        Our identity (messages addressed elsewhere are ignored; 0 = broadcast accepted).
    plans : mapping of mission_type to MissionPlan, optional
        Initial plans (e.g. loaded from persistence); missing types start empty.
    timing : TransferTiming
        Timeouts and retries.
    limits : MissionLimits
        Validation limits (max items etc.).
    on_plan_changed : callable(MissionPlan) -> None, optional
        Called with the new plan whenever one type's plan is replaced (upload accepted,
        MISSION_COUNT 0, MISSION_CLEAR_ALL) and *before* it is swapped in: if it raises
        (e.g. persisting failed), the stored plan stays as it was, no ACCEPTED is sent,
        and the exception propagates to the shell.

    Examples
    --------
    >>> transfer = MissionTransfer(1, 1)
    >>> out = transfer.handle(received_msg, now_s=12.0)   # doctest: +SKIP
    >>> out += transfer.tick(now_s=12.1)                  # doctest: +SKIP
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        *,
        plans: Mapping[int, MissionPlan] | None = None,
        timing: TransferTiming | None = None,
        limits: MissionLimits | None = None,
        on_plan_changed: Callable[[MissionPlan], None] | None = None,
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.timing = timing if timing is not None else TransferTiming()
        self.limits = limits if limits is not None else MissionLimits()
        self._on_plan_changed = on_plan_changed
        self._plans: dict[int, MissionPlan] = {
            t: MissionPlan(t, (), self.limits) for t in MISSION_TYPES
        }
        for mission_type, plan in (plans or {}).items():
            if plan.mission_type != mission_type:
                raise ValueError(
                    f"plans[{mission_type}] has mission_type {plan.mission_type}, "
                    f"expected {mission_type}"
                )
            self._plans[mission_type] = plan
        self._state: TransferState = Idle()

    # ------------------------------------------------------------------ accessors
    @property
    def state(self) -> TransferState:
        """The current state (Idle, Receiving or Sending), immutable."""
        return self._state

    def plan(self, mission_type: int) -> MissionPlan:
        """The stored plan of ``mission_type`` (0 mission, 1 fence, 2 rally)."""
        return self._plans[mission_type]

    # ------------------------------------------------------------------ events
    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[Outgoing]:
        """Process one received message.

        Parameters
        ----------
        msg : pymavlink message
            As received (its header names the sender). Types outside
            HANDLED_MESSAGE_TYPES and messages addressed to another system/component are
            ignored.
        now_s : float
            Monotonic clock [s].

        Returns
        -------
        list of Outgoing
            Replies, each addressed to the sender.
        """
        kind = msg.get_type()
        if kind not in HANDLED_MESSAGE_TYPES:
            return []
        if not is_addressed_to(msg, self.system_id, self.component_id):
            return []
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", mavlink.MAV_MISSION_TYPE_MISSION)
        state = self._state

        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_item_request(msg.seq, mission_type, sender, now_s)

        if isinstance(state, Receiving) and sender != state.partner:
            # One upload at a time: anyone else is told so; the upload continues.
            if kind == "MISSION_ACK":
                return []
            return [self._ack(sender, mission_type, mavlink.MAV_MISSION_DENIED)]

        if kind == "MISSION_COUNT":
            return self._start_upload(msg.count, mission_type, sender, now_s)
        if kind == "MISSION_REQUEST_LIST":
            return self._start_download(mission_type, sender, now_s)
        if kind == "MISSION_CLEAR_ALL":
            return self._clear(mission_type, sender)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, mission_type, sender, now_s)
        # MISSION_ACK: the partner ends its download, or cancels its upload (old plan kept).
        # An ACCEPTED one during an upload is a late or duplicated end of an earlier
        # download (a poor link delivers those), not a cancel.
        cancels_upload = isinstance(state, Receiving) and msg.type != mavlink.MAV_MISSION_ACCEPTED
        if (
            (cancels_upload or isinstance(state, Sending))
            and state.partner == sender
            and state.mission_type == mission_type
        ):
            self._state = Idle()
        return []

    def tick(self, now_s: float) -> list[Outgoing]:
        """Advance timers: re-request an overdue item, cancel after the last retry.

        Parameters
        ----------
        now_s : float
            Monotonic clock [s], same clock as :meth:`handle`.
        """
        state = self._state
        if isinstance(state, Receiving) and now_s >= state.deadline_s:
            if state.retries >= self.timing.item_max_retries:
                self._state = Idle()
                return [
                    self._ack(
                        state.partner, state.mission_type, mavlink.MAV_MISSION_OPERATION_CANCELLED
                    )
                ]
            self._state = replace(
                state, retries=state.retries + 1, deadline_s=now_s + self.timing.item_timeout_s
            )
            return [self._request(state.partner, state.mission_type, state.next_seq)]
        if isinstance(state, Sending) and now_s >= state.deadline_s:
            self._state = Idle()
        return []

    # ------------------------------------------------------------------ upload
    def _start_upload(
        self, count: int, mission_type: int, sender: tuple[int, int], now_s: float
    ) -> list[Outgoing]:
        self._state = Idle()  # a new COUNT from the partner supersedes anything running
        if mission_type not in MISSION_TYPES:
            return [self._ack(sender, mission_type, mavlink.MAV_MISSION_UNSUPPORTED)]
        if count > self.limits.max_items:
            return [
                *self._statustext(sender, f"{count} items, at most {self.limits.max_items}"),
                self._ack(sender, mission_type, mavlink.MAV_MISSION_NO_SPACE),
            ]
        if count == 0:
            self._replace_plan(MissionPlan(mission_type, (), self.limits))
            self._state = Idle(last_upload=None)
            return [self._ack(sender, mission_type, mavlink.MAV_MISSION_ACCEPTED)]
        self._state = Receiving(
            mission_type=mission_type,
            count=count,
            next_seq=0,
            partner=sender,
            deadline_s=now_s + self.timing.item_timeout_s,
            retries=0,
        )
        return [self._request(sender, mission_type, 0)]

    def _on_item(
        self,
        msg: mavlink.MAVLink_message,
        mission_type: int,
        sender: tuple[int, int],
        now_s: float,
    ) -> list[Outgoing]:
        state = self._state
        if isinstance(state, Idle):
            last = state.last_upload
            if last is not None and last[:2] == (sender, mission_type) and msg.seq == last[2] - 1:
                return [self._ack(sender, mission_type, last[3])]  # our ACK was lost
            return []
        if not isinstance(state, Receiving):
            return []
        if mission_type != state.mission_type:
            return [self._request(sender, state.mission_type, state.next_seq)]
        if msg.seq >= state.count:
            return self._finish_upload(
                state,
                MissionRejected(
                    mavlink.MAV_MISSION_INVALID_SEQUENCE,
                    f"seq {msg.seq} beyond count {state.count}",
                ),
            )
        if msg.seq != state.next_seq:
            # Out of order or a duplicate: drop it and ask again for the expected one
            # (spec). The partner is evidently alive, so the retry budget starts afresh.
            self._state = replace(state, retries=0, deadline_s=now_s + self.timing.item_timeout_s)
            return [self._request(sender, state.mission_type, state.next_seq)]
        try:
            item = MissionItem.from_message(msg)
        except MissionRejected as rejected:
            return self._finish_upload(state, rejected)
        items = (*state.items, item)
        if len(items) == state.count:
            try:
                plan = MissionPlan(state.mission_type, items, self.limits)
            except MissionRejected as rejected:
                return self._finish_upload(state, rejected)
            return self._finish_upload(state, None, plan)
        self._state = replace(
            state,
            items=items,
            next_seq=state.next_seq + 1,
            retries=0,
            deadline_s=now_s + self.timing.item_timeout_s,
        )
        return [self._request(sender, state.mission_type, state.next_seq + 1)]

    def _finish_upload(
        self,
        state: Receiving,
        rejected: MissionRejected | None,
        plan: MissionPlan | None = None,
    ) -> list[Outgoing]:
        self._state = Idle()
        if rejected is not None:
            self._state = Idle(
                last_upload=(state.partner, state.mission_type, state.count, rejected.result_code)
            )
            return [
                *self._statustext(state.partner, rejected.detail),
                self._ack(state.partner, state.mission_type, rejected.result_code),
            ]
        assert plan is not None
        self._replace_plan(plan)
        self._state = Idle(
            last_upload=(
                state.partner,
                state.mission_type,
                state.count,
                mavlink.MAV_MISSION_ACCEPTED,
            )
        )
        return [self._ack(state.partner, state.mission_type, mavlink.MAV_MISSION_ACCEPTED)]

    # ------------------------------------------------------------------ download
    def _start_download(
        self, mission_type: int, sender: tuple[int, int], now_s: float
    ) -> list[Outgoing]:
        self._state = Idle()
        if mission_type not in MISSION_TYPES:
            return [self._ack(sender, mission_type, mavlink.MAV_MISSION_UNSUPPORTED)]
        plan = self._plans[mission_type]
        if plan.count > 0:
            self._state = Sending(
                mission_type, sender, plan, now_s + self.timing.download_idle_timeout_s
            )
        count = mavlink.MAVLink_mission_count_message(
            sender[0], sender[1], plan.count, mission_type
        )
        return [Outgoing(count, sender)]

    def _on_item_request(
        self, seq: int, mission_type: int, sender: tuple[int, int], now_s: float
    ) -> list[Outgoing]:
        state = self._state
        in_session = (
            isinstance(state, Sending)
            and state.partner == sender
            and state.mission_type == mission_type
        )
        if in_session:
            plan = state.plan
        elif mission_type in MISSION_TYPES:
            plan = self._plans[mission_type]  # late re-request, or a second reader
        else:
            return [self._ack(sender, mission_type, mavlink.MAV_MISSION_UNSUPPORTED)]
        if not 0 <= seq < plan.count:
            return [self._ack(sender, mission_type, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        reply = Outgoing(plan[seq].to_message(sender[0], sender[1]), sender)
        if in_session:
            if seq == plan.count - 1:
                self._state = Idle()  # MAVProxy sends no final ACK: do not wait for one
            else:
                self._state = replace(state, deadline_s=now_s + self.timing.download_idle_timeout_s)
        return [reply]

    # ------------------------------------------------------------------ clear
    def _clear(self, mission_type: int, sender: tuple[int, int]) -> list[Outgoing]:
        self._state = Idle()
        if mission_type == MAV_MISSION_TYPE_ALL:
            types: tuple[int, ...] = MISSION_TYPES
        elif mission_type in MISSION_TYPES:
            types = (mission_type,)
        else:
            return [self._ack(sender, mission_type, mavlink.MAV_MISSION_UNSUPPORTED)]
        for each in types:
            self._replace_plan(MissionPlan(each, (), self.limits))
        return [self._ack(sender, mission_type, mavlink.MAV_MISSION_ACCEPTED)]

    # ------------------------------------------------------------------ helpers
    def _replace_plan(self, plan: MissionPlan) -> None:
        if self._on_plan_changed is not None:
            self._on_plan_changed(plan)
        self._plans[plan.mission_type] = plan

    @staticmethod
    def _ack(target: tuple[int, int], mission_type: int, result: int) -> Outgoing:
        msg = mavlink.MAVLink_mission_ack_message(target[0], target[1], result, mission_type)
        return Outgoing(msg, target)

    @staticmethod
    def _request(target: tuple[int, int], mission_type: int, seq: int) -> Outgoing:
        msg = mavlink.MAVLink_mission_request_int_message(target[0], target[1], seq, mission_type)
        return Outgoing(msg, target)

    @staticmethod
    def _statustext(target: tuple[int, int], text: str) -> list[Outgoing]:
        # The only place a MAVLink vehicle can say *why* it refused a plan.
        encoded = text.encode("ascii", errors="replace")[:_STATUSTEXT_LEN]
        msg = mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, encoded)
        return [Outgoing(msg, target)]
