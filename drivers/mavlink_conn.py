"""One pymavlink connection, safe to share between a receive thread and senders.

The only module that imports pymavlink (for the link and the simulator's face):
MAVLink 2 (``MAVLINK20=1`` is set before the import) and the ardupilotmega
dialect. pymavlink's parser and packer share state (sequence number, signing
timestamp), so every receive and send goes through one lock; each holds it
for a few tens of microseconds. Signing is installed with the fixes of
``mavlink_signing``; a ``.tlog`` of both directions is kept if asked.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"  # must precede the pymavlink import: selects the MAVLink 2 dialects
from pymavlink import mavutil  # noqa: E402

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # pymavlink was imported before us without MAVLINK20
    mavutil.set_dialect("ardupilotmega")

from drivers.link import LinkError  # noqa: E402
from drivers.mavlink_signing import SigningKeyError, install_signing, signing_counters  # noqa: E402
from drivers.mavlink_tlog import TlogWriter  # noqa: E402

A: Any = mavutil.mavlink
"""The ardupilotmega MAVLink 2 dialect module (message ids, enums, constants)."""

_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")


def parse_url(url: str) -> tuple[str, int | None]:
    """pymavlink device string and serial baud (None for sockets) from our URL.

    ``udpin:H:P``, ``udpout:H:P``, ``tcp:H:P``, ``tcpin:H:P`` go to pymavlink as
    they are; ``serial:/dev/ttyACM0:115200``, ``/dev/ttyACM0`` or
    ``/dev/ttyUSB0,57600`` open a serial port (default 115200 baud).

    Raises:
        LinkError: an unknown scheme.
    """
    serial = url[len("serial:"):] if url.startswith("serial:") else url if url.startswith(("/dev/", "COM")) else None
    if serial is not None:
        dev, _, baud = serial.replace(",", ":").rpartition(":")
        return (dev, int(baud)) if baud.isdigit() and dev else (serial, 115200)
    if url.split(":", 1)[0] not in _SCHEMES:
        raise LinkError(f"mavlink URL {url!r}: expected udpin:|udpout:|tcp:|tcpin:HOST:PORT, "
                        "serial:DEV[:BAUD] or /dev/DEV[:BAUD]")
    return url, None


def _holds_whole_frame(data: bytes) -> bool:
    """True if ``data`` contains a complete MAVLink 1 or 2 frame after some (skippable) junk."""
    for i, byte in enumerate(data):
        if byte == 0xFD and i + 3 <= len(data):  # v2: 10-byte header + payload + CRC (+13 signature)
            size = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
        elif byte == 0xFE and i + 2 <= len(data):  # v1: 6-byte header + payload + CRC
            size = 8 + data[i + 1]
        else:
            continue
        if len(data) - i >= size:
            return True
    return False


class MavConnection:
    """A locked pymavlink connection.

    Args:
        url: see ``parse_url``.
        source_system, source_component: our MAVLink ids.
        signing_key: 32-byte key: sign everything, accept only good signatures.
        allow_unsigned_ids: message ids accepted unsigned (never with a bad signature).
        tlog_path: log every packet, both directions, to this .tlog.

    Raises:
        LinkError: bad URL, socket error, bad key or unwritable tlog.
    """

    def __init__(self, url: str, source_system: int, source_component: int, signing_key: bytes | None = None,
                 allow_unsigned_ids: Iterable[int] = (), tlog_path: str | Path | None = None) -> None:
        device, baud = parse_url(url)
        try:
            kwargs: dict[str, Any] = {"source_system": source_system, "source_component": source_component}
            if baud is not None:
                kwargs["baud"] = baud
            self._conn = mavutil.mavlink_connection(device, **kwargs)
        except (OSError, ValueError) as err:
            raise LinkError(f"mavlink URL {url!r}: {err}") from None
        self._lock = threading.Lock()
        self.partial_frames_dropped = 0
        self.peer_closed = False
        if isinstance(self._conn, mavutil.mavtcp):  # pymavlink prints on every read after a TCP close
            self._conn.handle_eof = self._conn.handle_disconnect = self._on_peer_closed
        self.tlog: TlogWriter | None = None
        try:
            if signing_key is not None:
                install_signing(self._conn, signing_key, allow_unsigned_ids)
            if tlog_path is not None:
                self.tlog = TlogWriter(tlog_path)
                self._conn.mav.set_send_callback(self.tlog.write_message)
        except (SigningKeyError, OSError) as err:
            self._conn.close()
            raise LinkError(f"mavlink: {err}") from None

    @property
    def fd(self) -> int:
        """File descriptor to wait on with ``select``."""
        return int(self._conn.fd)

    @property
    def mav(self) -> Any:
        """pymavlink's MAVLink object (for ``*_encode``; send through this class)."""
        return self._conn.mav

    @property
    def local_port(self) -> int | None:
        """The local UDP/TCP port, if any."""
        port = getattr(self._conn, "port", None)
        try:
            return int(port.getsockname()[1]) if port is not None else None
        except (OSError, AttributeError, TypeError):
            return None

    def _on_peer_closed(self) -> None:
        self.peer_closed = True

    def recv(self) -> Any:
        """The next parsed message (BAD_DATA included) or None when nothing is waiting.

        Raises:
            ConnectionError: the TCP peer closed the connection (the socket stays at EOF).
        """
        if self.peer_closed:
            raise ConnectionError("the TCP peer closed the connection")
        with self._lock:
            self._drop_partial_frame()
            msg = self._conn.recv_msg()
            if msg is not None and self.tlog is not None and msg.get_type() != "BAD_DATA":
                self.tlog.write_message(msg)
        return msg

    def _drop_partial_frame(self) -> None:
        """UDP: a frame never spans datagrams, so a truncated frame left over from the last
        datagram is junk. pymavlink would glue it to the next datagram and lose that one's
        first message too; drop it instead (counted in ``partial_frames_dropped``).

        Whole frames still buffered (several messages in one datagram) are kept.
        """
        if not isinstance(self._conn, mavutil.mavudp):
            return
        mav = self._conn.mav
        rest = bytes(mav.buf[mav.buf_index:])
        if not rest or _holds_whole_frame(rest):
            return
        mav.buf = bytearray()
        mav.buf_index = 0
        self.partial_frames_dropped += 1

    def send(self, name: str, *fields: Any) -> None:
        """Send one message, e.g. ``send("heartbeat", type, autopilot, ...)`` (``<name>_send``)."""
        with self._lock:
            getattr(self._conn.mav, f"{name}_send")(*fields)

    def send_as(self, source_system: int, name: str, *fields: Any) -> None:
        """``send`` with another source system id for this one message."""
        with self._lock:
            mav = self._conn.mav
            own, mav.srcSystem = mav.srcSystem, source_system
            try:
                getattr(mav, f"{name}_send")(*fields)
            finally:
                mav.srcSystem = own

    def send_batch(self, messages: Sequence[Any]) -> None:
        """Send encoded messages in one datagram (MAVLink over UDP allows several per datagram)."""
        with self._lock:
            mav = self._conn.mav
            buf = bytearray()
            for msg in messages:
                buf += msg.pack(mav)
                mav.seq = (mav.seq + 1) % 256
                mav.total_packets_sent += 1
                if self.tlog is not None:
                    self.tlog.write_message(msg)
            self._conn.write(bytes(buf))

    def signing_counters(self) -> dict[str, float]:
        """pymavlink's signing counters."""
        return signing_counters(self._conn)

    def flush_tlog(self) -> None:
        """Push the tlog's buffered packets to the OS."""
        if self.tlog is not None:
            self.tlog.flush()

    def close(self) -> None:
        """Close the socket and the tlog."""
        with self._lock:
            self._conn.close()
            if self.tlog is not None:
                self.tlog.close()
