"""One operator in control (QGroundControl's and Cockpit's single-GCS-in-control rule). Pure: no clocks.

Any number of clients may watch the loop's status; one at a time holds *control*, a
lease it renews. Protocol (the wire is ``runtime.commands``' module docstring):

- every request through the operator port carries the client's ``client`` id (a
  random secret per client) and a ``name`` shown to the others;
- ``status`` and ``estop`` are obeyed from anyone, always (e-stop is never refused);
- any other command from a client while nobody holds control grants it control
  (the first one to command takes it); while another client holds it, it is refused
  with the holder's name and how to take over;
- ``take_control`` takes (or renews) it; with ``{"force": true}`` it asks to take it
  over from another holder (the client asks its own operator to confirm first): the
  status shows the request (``control.request``) and the holder's operator is asked
  in turn; ``answer_takeover`` ``{"allow": bool}`` from the holder hands control over
  or refuses; with no answer within ``confirm_s`` (the holder's operator is away)
  control passes to the requester. The one who lost control sees it in
  ``control.previous``;
- ``release_control`` gives it up (to a pending requester, if any); a lease not
  renewed for ``lease_s`` lapses.

The status shows ``control: {holder, tag, since_s, expires_in_s, previous}``: the
holder's name and ``tag``, a short hash of its id, by which a client recognises
itself (``tag_of``) without the id, a secret, being published. The ids identify
clients, they do not authenticate them: who may reach ``loop/command`` at all is
zenoh's access control (``drivers.zenoh.session``, docs/guides/security.md).
Requests made inside the loop's process (``client`` None) are not subject to it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

FREE_COMMANDS = frozenset({"status", "estop"})
"""Obeyed from any client, whoever holds control."""

LEASE_S = 3.0
"""How long control lasts without a renewal, s (clients renew about every second)."""

CONFIRM_S = 10.0
"""How long the holder's operator has to answer a take-over request, s."""


def tag_of(client_id: str) -> str:
    """The short public tag of a client id (what the status shows instead of the id)."""
    return hashlib.sha256(client_id.encode()).hexdigest()[:8]


@dataclass(frozen=True)
class Client:
    """Who sent a request: its secret id and the name it shows."""

    id: str
    name: str


class ControlLease:
    """Who holds control and until when (times in the loop's clock, s)."""

    def __init__(self, lease_s: float = LEASE_S, confirm_s: float = CONFIRM_S) -> None:
        self.lease_s, self.confirm_s = lease_s, confirm_s
        self.request: Client | None = None
        self.request_deadline_s = 0.0
        self.holder: Client | None = None
        self.since_s = 0.0
        self.expires_s = 0.0
        self.previous: str | None = None
        self.refused = 0

    def current(self, now_s: float) -> Client | None:
        """The holder, or None when nobody holds control (or the lease lapsed); a take-over request
        the holder did not answer in time is granted here."""
        if self.holder is not None and now_s > self.expires_s:
            self.previous, self.holder = f"{self.holder.name} (lease lapsed)", None
        if self.request is not None and (self.holder is None or now_s >= self.request_deadline_s):
            by, self.request = self.request, None
            if self.holder is not None:
                self.previous = f"{self.holder.name} (no answer; taken over by {by.name})"
            self.holder = None
            self._grant(by, now_s)
        return self.holder

    def _grant(self, client: Client, now_s: float) -> None:
        if self.holder is None or self.holder.id != client.id:
            self.since_s = now_s
        self.holder, self.expires_s = client, now_s + self.lease_s

    def check(self, client: Client, cmd: str, now_s: float) -> str | None:
        """Why ``client`` may not send ``cmd`` now, or None (a command by the holder renews; the first
        command while nobody holds control grants it)."""
        if cmd in FREE_COMMANDS:
            return None
        holder = self.current(now_s)
        if holder is None or holder.id == client.id:
            self._grant(client, now_s)
            return None
        self.refused += 1
        return f"{holder.name} is in control; you are watching (take over with take_control force, after asking them)"

    def take(self, client: Client, force: bool, now_s: float) -> tuple[bool, str]:
        """``take_control``: take, renew or (``force``) take over control."""
        holder = self.current(now_s)
        if holder is not None and holder.id != client.id:
            if not force:
                self.refused += 1
                return False, f"{holder.name} is in control; take_control with force asks them to hand it over"
            if self.request is None or self.request.id != client.id:
                self.request, self.request_deadline_s = client, now_s + self.confirm_s
            wait = self.request_deadline_s - now_s
            return True, (f"asked {holder.name} to hand control over; yours in {wait:.0f} s unless they refuse")
        renewed = holder is not None and holder.id == client.id
        self._grant(client, now_s)
        return True, "control renewed" if renewed else f"{client.name} in control"

    def answer(self, client: Client, allow: bool, now_s: float) -> tuple[bool, str]:
        """``answer_takeover``: the holder hands control to the requester, or refuses."""
        holder = self.current(now_s)
        if holder is None or holder.id != client.id:
            return False, "you are not in control"
        if self.request is None:
            return False, "nobody asked for control"
        by, self.request = self.request, None
        if not allow:
            self.previous = f"{by.name} asked; {holder.name} refused"
            return True, f"refused {by.name}'s take-over"
        self.previous, self.holder = f"{holder.name} (handed over to {by.name})", None
        self._grant(by, now_s)
        return True, f"control handed over to {by.name}"

    def release(self, client: Client, now_s: float) -> tuple[bool, str]:
        """``release_control``: the holder gives control up."""
        holder = self.current(now_s)
        if holder is None or holder.id != client.id:
            if self.request is not None and self.request.id == client.id:
                self.request = None
                return True, "take-over request withdrawn"
            return False, "you are not in control"
        self.previous, self.holder = f"{holder.name} (released)", None
        if self.request is not None:
            by, self.request = self.request, None
            self._grant(by, now_s)
            return True, f"control released to {by.name}"
        return True, "control released"

    def view(self, now_s: float) -> dict[str, Any]:
        """The status's ``control`` record."""
        holder = self.current(now_s)
        return {
            "holder": holder.name if holder else None,
            "tag": tag_of(holder.id) if holder else None,
            "since_s": self.since_s if holder else None,
            "expires_in_s": max(0.0, self.expires_s - now_s) if holder else None,
            "previous": self.previous,
            "refused": self.refused,
            "request": (
                {
                    "by": self.request.name,
                    "tag": tag_of(self.request.id),
                    "in_s": max(0.0, self.request_deadline_s - now_s),
                }
                if self.request
                else None
            ),
        }
