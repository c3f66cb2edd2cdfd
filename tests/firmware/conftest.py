"""Tests against the real ArduSub firmware (SITL, ``find_run_sitl``), skipped with the reason where absent.

Each module starts its own firmware on a free UDP port and a free SITL
instance (its TCP ports), with an EXTRA.parm the test writes
(``MAV_GCS_SYSID 200``: the ground station's id, as docs/ardusub/setup.md
says). Everything is on 127.0.0.1. Nothing asserts timing: waits are
generous and bounds on tracking have margin.
"""

from __future__ import annotations

import math
import select
import socket
import threading
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from drivers.ardusub.sitl import find_run_sitl, free_instance
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.control.estimation.depth_fusion import FusionParams
from groundstation.firmware.rig import SitlRig
from groundstation.runtime.ardusub_setup import mavlink_link_options
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig
from tests.helpers import wait_for

RUN_SITL = find_run_sitl()
require_sitl = pytest.mark.skipif(
    RUN_SITL is None, reason="ArduSub SITL not found: ../shared/ardusub/run-sitl (or RPD_ARDUSUB_RUN_SITL) is absent"
)
VEHICLE = "ardusub_sitl"
PARAMS = load_vehicle(VEHICLE)
RATE_HZ = 100.0
"""The control rate, and the telemetry rate asked of the firmware (it delivers 100 Hz: measured)."""


@pytest.fixture(scope="module")
def make_rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., SitlRig]]:
    """Factory of ready firmware rigs (closed at the end of the module)."""
    rigs: list[SitlRig] = []

    def make(link_options: dict[str, Any] | None = None, **kw: Any) -> SitlRig:
        options = {**mavlink_link_options(VEHICLE, PARAMS), **(link_options or {})}  # as `groundstation run`
        rig = SitlRig(
            PARAMS,
            free_instance(),
            rate_hz=RATE_HZ,
            log_dir=tmp_path_factory.mktemp("sitl"),
            link_options=options,
            **kw,
        )
        rigs.append(rig)
        rig.wait_ready(90.0)
        link = rig.link
        assert link is not None  # and the streams it asked for flowing (the firmware pauses while it boots)
        wait_for(
            lambda: link.stats().detail.get("rate_hz:SCALED_PRESSURE2", 0) > 50, 60.0, what="100 Hz depth messages"
        )
        return rig

    yield make
    for rig in rigs:
        rig.close()


def make_loop(
    rig: SitlRig,
    controller: str = "rpd",
    depth_m: float = 1.0,
    axes: str = "z",
    heading: str = "",
    fusion: FusionParams | None = None,
    grace_s: float | None = None,
    gains: str | None = None,
    actuation_delay_s: float = 0.0,
) -> ControlLoop:
    """A real-time control loop holding ``depth_m`` over the rig's link, with the preset's gains
    (``axes`` under closed-loop control; ``heading``: e.g. "+heading:5=90" turns; ``fusion``: the
    depth estimate, default the complementary filter; ``grace_s``: a link loss shorter than this
    resumes by itself, default the product's; ``gains``: a gains file instead of the preset's;
    ``actuation_delay_s``: ``LoopConfig.actuation_delay_s``)."""
    make, names = controller_factory(PARAMS, VEHICLE, gains)
    cfg = LoopConfig(
        rate_hz=RATE_HZ,
        controller=controller,
        controllers=names,
        trajectory=f"hold:{depth_m}:3600{heading}",
        axes=axes,
        turn_rate_deg_s=20.0,
        vehicle_id="fw",
        vehicle_name=PARAMS.name,
        safety=SafetyConfig(
            stale_after_s=2.0,  # generous: the SITL pauses under load
            **({} if grace_s is None else {"grace_s": grace_s}),
        ),
        fusion=fusion or FusionParams(),
        actuation_delay_s=actuation_delay_s,
    )
    assert rig.link is not None
    return ControlLoop(rig.link, PARAMS, make, cfg, truth_depth=rig.truth_depth)


def run_on(loop: ControlLoop) -> Callable[[], None]:
    """For ``wait_for(..., between=run_on(loop))``: run the real-time loop on for 0.2 s between polls."""
    return lambda: loop.run(loop.t_s + 0.2)


def frames(datagram: bytes) -> list[bytes]:
    """Split a datagram into MAVLink 1/2 frames (junk dropped)."""
    out, i = [], 0
    while i < len(datagram):
        b = datagram[i]
        if b == 0xFD and i + 2 < len(datagram):
            size = 12 + datagram[i + 1] + (13 if datagram[i + 2] & 0x01 else 0)
        elif b == 0xFE and i + 1 < len(datagram):
            size = 8 + datagram[i + 1]
        else:
            i += 1
            continue
        out.append(datagram[i : i + size])
        i += size
    return out


def msg_id(frame: bytes) -> int:
    """The message id of one frame."""
    if frame[0] == 0xFD:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


class UdpRelay:
    """Real UDP between the firmware and the link, able to drop what the ground station sends.

    The firmware sends to ``port``; the relay forwards to the link's port from a
    socket of its own, and forwards the link's replies back. ``drop`` is a set
    of message ids to drop on the way up, or ``"all"``.
    """

    def __init__(self, link_port: int) -> None:
        self._down = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._down.bind(("127.0.0.1", 0))
        self._up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._up.bind(("127.0.0.1", 0))
        self.port = int(self._down.getsockname()[1])
        self._link = ("127.0.0.1", link_port)
        self._firmware: tuple[str, int] | None = None
        self.drop: set[int] | str = set()
        self.dropped = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="udp-relay", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            readable, _, _ = select.select([self._down, self._up], [], [], 0.05)
            for sock in readable:
                data, addr = sock.recvfrom(65535)
                if sock is self._down:
                    self._firmware = addr
                    self._up.sendto(data, self._link)
                elif self._firmware is not None:
                    kept = [f for f in frames(data) if not (self.drop == "all" or msg_id(f) in self.drop)]
                    self.dropped += len(frames(data)) - len(kept)
                    if kept:
                        self._down.sendto(b"".join(kept), self._firmware)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._down.close()
        self._up.close()


def finite(x: float) -> bool:
    return isinstance(x, float) and math.isfinite(x)
