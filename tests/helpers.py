"""Helpers shared by the tests: waiting for an event (never a fixed pause), in threads and in a Textual app.

A test waits for what it needs to see, with a generous timeout that only bounds a failure:
under CPU load the event comes later, the test still passes.
"""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable
from typing import TypeVar

import pytest

T = TypeVar("T")


def wait_for(
    predicate: Callable[[], T],
    timeout_s: float = 10.0,
    interval_s: float = 0.01,
    what: str = "condition",
    *,
    between: Callable[[], object] | None = None,
    detail: Callable[[], str] | None = None,
) -> T:
    """Poll ``predicate`` until it returns something truthy, and return that; fail the test on timeout.

    Between two polls: ``between()`` if given (e.g. run a control loop on for 0.2 s), else a sleep
    of ``interval_s``. ``detail()`` adds what was last seen to the failure message.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(_timed_out(timeout_s, what, detail))
        if between is not None:
            between()
        else:
            time.sleep(interval_s)


async def until(
    predicate: Callable[[], T],
    pause: Callable[[float], Awaitable[object]],
    timeout_s: float = 15.0,
    what: str = "condition",
    detail: Callable[[], str] | None = None,
) -> T:
    """``wait_for`` in an event loop: ``await pause(0.05)`` between polls (Textual's ``pilot.pause``)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(_timed_out(timeout_s, what, detail))
        await pause(0.05)


def _timed_out(timeout_s: float, what: str, detail: Callable[[], str] | None) -> str:
    return f"timed out after {timeout_s} s waiting for {what}" + (f"; {detail()}" if detail is not None else "")
