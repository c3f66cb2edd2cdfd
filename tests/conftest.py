"""Shared fixtures: free loopback endpoints, real zenoh peers (helpers to import: ``tests.helpers``);
the groups the parallel suite keeps together.

Everything here talks to 127.0.0.1 only, with multicast and gossip scouting off.

In parallel (``pytest -n 2 --dist loadgroup``, as ``make test`` runs it) each worker takes whole
groups: by default a test module is one group, so its module fixtures (a firmware boot, an
identification flight) are set up once; every test against the ArduSub firmware is one group
(one firmware at a time); the test that loads every CPU with busy processes is a group of its
own. The real-time tests (``REALTIME``) are left to a serial run beside the parallel one
(``make test``: ``tests/suite.py``). Ports are the OS's free ones and firmware instances are chosen free
(``drivers.ardusub.sitl.free_instance``), so two workers never share one.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from drivers.host.ports import free_endpoint

TESTS = Path(__file__).resolve().parent
FIRMWARE_BESIDE_CHECKOUT = TESTS.parent.parent / "shared" / "ardusub" / "run-sitl"
"""Where the development and CI machines keep the ArduSub SITL firmware: the firmware tests use it
unless ``RPD_ARDUSUB_RUN_SITL`` names another (``drivers.ardusub.sitl.find_run_sitl``)."""
if FIRMWARE_BESIDE_CHECKOUT.is_file():
    os.environ.setdefault("RPD_ARDUSUB_RUN_SITL", str(FIRMWARE_BESIDE_CHECKOUT))
GROUPS = {
    "firmware": "firmware",
    "integration/test_failsafe_under_load.py": "cpu-load",
    # the module's lockstep profiles are one fixture; its three live-link tests need none of it
    "integration/test_mavlink_loop.py::test_a_stalled": "mavlink-live",
    "integration/test_mavlink_loop.py::test_vehicle_killed": "mavlink-live",
    "integration/test_mavlink_loop.py::test_groundstation_run": "mavlink-live",
}
"""Tests (a folder, a module, or a module's tests by name prefix, relative to tests/) kept in one group."""

REALTIME = ("firmware", "integration/test_failsafe_under_load.py", "contract/test_sim_zenoh.py::test_realtime")
"""Tests that fly in real time against a clock they do not own (the ArduSub firmware, CPU-bound processes
started on purpose, sensor rates): marked ``realtime``; ``make test`` runs them one at a time beside the
parallel part (``tests/suite.py``): together they take about half a core, and two firmwares, or the
CPU-bound processes beside a firmware, would compete for what the parallel part leaves."""


LONG_FIRST = (
    "integration/test_commission_face.py",
    "integration/test_identify_flight.py",
    "integration/test_bench_anchors.py",
    "integration/test_mavlink_loop.py",
    "integration/test_study_cluster.py",
    "test_docs.py",
)
"""The longest modules (minutes of flying in real time each): collected first, so that in parallel they
start at once instead of one of them running alone at the end of the suite."""


def _relative(path: Path) -> str:
    """A test module's path relative to tests/, as ``GROUPS``, ``REALTIME`` and ``LONG_FIRST`` name it."""
    return path.resolve().relative_to(TESTS).as_posix()


def _long_first_rank(item: pytest.Item) -> int:
    relative = _relative(item.path)
    return next((i for i, module in enumerate(LONG_FIRST) if relative == module), len(LONG_FIRST))


def _matches(prefix: str, relative: str, name: str) -> bool:
    module, _, test = prefix.partition("::")
    return (relative == module or relative.startswith(module + "/")) and name.startswith(test)


def group_of(path: Path, name: str = "") -> str:
    """The parallel suite's group of test ``name`` in the module at ``path`` (the module's path unless
    ``GROUPS`` names it)."""
    relative = _relative(path)
    return next((group for prefix, group in GROUPS.items() if _matches(prefix, relative, name)), relative)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The longest modules first (``LONG_FIRST``), every test in its group (``xdist_group``; without
    pytest-xdist the mark is inert), the real-time ones marked ``realtime``."""
    xdist = config.pluginmanager.hasplugin("xdist")
    items.sort(key=_long_first_rank)  # stable: the order within a module is kept
    for item in items:
        relative = _relative(item.path)
        if any(_matches(prefix, relative, item.name) for prefix in REALTIME):
            item.add_marker(pytest.mark.realtime)
        if xdist:
            item.add_marker(pytest.mark.xdist_group(group_of(item.path, item.name)))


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
