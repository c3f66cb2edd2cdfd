"""Operator interface of the control loop over zenoh (for the TUI and scripts).

- status published on ``auv/<id>/loop/status`` (JSON, see ``groundstation.runtime.status``);
- requests on the queryable ``auv/<id>/loop/command``: the zenoh callback thread
  validates the request, queues it, and waits (at most ``reply_timeout_s``) for
  the loop to answer at its next tick; the loop itself never blocks here;
- a liveliness token ``auv/<id>/alive/loop``.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import zenoh

from drivers.zenoh import wire
from groundstation.runtime.control_lease import Client, tag_of

if TYPE_CHECKING:
    from groundstation.runtime.loop import PendingRequest


@dataclass
class ZenohRequest:
    """A request parked until the loop answers it."""

    cmd: str
    args: dict[str, Any]
    client: Client | None = None
    done: threading.Event = field(default_factory=threading.Event)
    ok: bool = False
    reason: str = "no answer from the loop"

    def respond(self, ok: bool, reason: str) -> None:
        """Called by the loop thread."""
        self.ok, self.reason = ok, reason
        self.done.set()


def _client_of(obj: dict[str, Any]) -> Client:
    """Who sent a request (``runtime.control_lease``): its ``client`` id and ``name`` (anonymous: "")."""
    cid, name = obj.get("client", ""), obj.get("name", "")
    if not isinstance(cid, str) or not isinstance(name, str) or len(cid) > 128 or len(name) > 128:
        raise wire.WireError("client and name must be strings of at most 128 characters")
    return Client(cid, name or (f"client {tag_of(cid)}" if cid else "anonymous"))


class ZenohOperatorPort:
    """``OperatorPort`` on a zenoh session (the session is the caller's to close)."""

    def __init__(
        self, session: zenoh.Session, vehicle_id: str, reply_timeout_s: float = 2.0, load_timeout_s: float = 30.0
    ) -> None:
        self._timeout = reply_timeout_s
        self._load_timeout = load_timeout_s  # set_reference: answered once the file is parsed
        self._queue: queue.SimpleQueue[ZenohRequest] = queue.SimpleQueue()
        self._in_flight = 0
        self._idle = threading.Condition()
        self.rejected = 0
        self._status_pub = session.declare_publisher(wire.key(vehicle_id, wire.LOOP_STATUS))
        self._queryable = session.declare_queryable(wire.key(vehicle_id, wire.LOOP_COMMAND), self._on_query)
        self._token = session.liveliness().declare_token(wire.key(vehicle_id, wire.ALIVE_LOOP))

    def _on_query(self, query: zenoh.Query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            cmd, args = wire.decode_request(payload, wire.LOOP_COMMANDS)
            client = _client_of(wire.decode_json(payload))
        except wire.WireError as err:
            self.rejected += 1
            query.reply(query.key_expr, wire.encode_reply(False, f"rejected: {err}"))
            return
        req = ZenohRequest(cmd, args, client)
        with self._idle:
            self._in_flight += 1
        try:
            self._queue.put(req)
            if not req.done.wait(self._load_timeout if cmd == "set_reference" else self._timeout):
                req.reason = "the loop did not answer in time"
            query.reply(query.key_expr, wire.encode_reply(req.ok, req.reason))
        finally:
            with self._idle:
                self._in_flight -= 1
                self._idle.notify_all()

    def poll(self) -> list[PendingRequest]:
        """Requests that arrived since the last poll (never blocks; none, the common case, costs no
        exception on the tick's path)."""
        if self._queue.empty():
            return []
        out: list[PendingRequest] = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return out

    def publish_status(self, status: dict[str, Any]) -> None:
        """Publish one status record."""
        self._status_pub.put(wire.encode_json(status))

    def close(self, drain_s: float = 2.0) -> None:
        """Answer what is still queued ("loop stopped"), let the replies in flight go out (at most
        ``drain_s``: e.g. the ack of the ``shutdown`` that stopped the loop), then undeclare the
        token, queryable and publisher (idempotent)."""
        while True:  # release anyone still waiting
            try:
                self._queue.get_nowait().respond(False, "loop stopped")
            except queue.Empty:
                break
        with self._idle:
            self._idle.wait_for(lambda: self._in_flight == 0, drain_s)
        for entity in (self._token, self._queryable, self._status_pub):
            try:
                entity.undeclare()
            except Exception:
                pass
