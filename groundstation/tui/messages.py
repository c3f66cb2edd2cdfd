"""Textual messages the ground-station TUI passes between its parts.

``LoopPresence`` is posted from zenoh's callback threads (``post_message`` is
thread-safe, ecosystem notes §5; statuses are queued for the next frame instead,
``app._inbox``), ``CommandResult`` from the worker thread that waited for the
loop's reply. None of them ever blocks the sender.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from textual.message import Message


@dataclass
class LoopPresence(Message):
    """The loop's liveliness token appeared (``alive=True``) or vanished."""

    alive: bool = False


@dataclass
class CommandResult(Message):
    """The loop's reply to an operator command (or why there was none)."""

    cmd: str = ""
    ok: bool = False
    reason: str = ""
    args: dict[str, Any] = field(default_factory=dict)
