"""Shared fixtures: free loopback endpoints, real zenoh peers (helpers to import: ``tests.helpers``).

Everything here talks to 127.0.0.1 only, with multicast and gossip scouting off.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from drivers.host.ports import free_endpoint


@pytest.fixture
def endpoint() -> str:
    """A fresh free zenoh endpoint for one test."""
    return free_endpoint()


@pytest.fixture
def zenoh_peer() -> Iterator[Callable[..., object]]:
    """Factory opening real zenoh peers (closed at teardown): ``zenoh_peer(listen=[..], connect=[..])``."""
    from drivers.zenoh.session import open_session

    sessions = []

    def make(**kwargs: object) -> object:
        s = open_session(**kwargs)  # type: ignore[arg-type]
        sessions.append(s)
        return s

    yield make
    for s in sessions:
        s.close()
