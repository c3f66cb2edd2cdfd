"""One pymavlink connection, safe to share between a receive thread and senders.

The only module that imports pymavlink: everything else in the project reaches
it through the names here (``A``, ``MavConnection``, ``mavlink_connection``,
``mavutil``). MAVLink 2 and the ardupilotmega dialect: ``A`` is pymavlink's
generated MAVLink 2 ardupilotmega module, which has no side effect when imported.
``mavutil`` is imported only when a connection is made; there, as pymavlink asks,
``MAVLINK20=1`` (MAVLink 2) and ``MAVLINK_DIALECT`` (if unset: ardupilotmega)
are set in the environment before ``pymavlink.mavutil`` loads, and the dialect is
named to ``mavutil.mavlink_connection``. Importing this module changes nothing
in ``os.environ``.

pymavlink's parser and packer share state (sequence number, signing
timestamp), so every receive and send goes through one lock; each holds it
for a few tens of microseconds. Signing is installed with the fixes of
``mavlink_signing``; a ``.tlog`` of both directions is kept if asked.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as _ardupilotmega

from drivers.link import LinkError
from drivers.mavlink.signing import SigningKeyError, install_signing, signing_counters
from drivers.mavlink.tlog import TlogWriter

A: Any = _ardupilotmega
"""The ardupilotmega MAVLink 2 dialect module (message ids, enums, constants, message classes)."""

DIALECT = "ardupilotmega"


def mavutil() -> ModuleType:
    """pymavlink's ``mavutil``, speaking MAVLink 2 in the ardupilotmega dialect.

    Imported on the first call, with ``MAVLINK20=1`` and ``MAVLINK_DIALECT`` (kept if
    set, else ardupilotmega) in the environment before it loads: pymavlink reads both
    when it picks its dialect module. If something imported ``mavutil`` earlier without
    them, its dialect is set again here (``mavutil.set_dialect``).
    """
    os.environ["MAVLINK20"] = "1"
    os.environ.setdefault("MAVLINK_DIALECT", DIALECT)
    from pymavlink import mavutil as module

    if module.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
        module.set_dialect(DIALECT)
    return module


def mavlink_connection(device: str, **kwargs: Any) -> Any:
    """A plain pymavlink connection (``mavutil.mavlink_connection``) in MAVLink 2, ardupilotmega.

    For a ``.tlog`` file, a bench's bare round trip or a test's raw peer; the link and the
    simulator's face use ``MavConnection``.
    """
    return mavutil().mavlink_connection(device, dialect=kwargs.pop("dialect", DIALECT), **kwargs)


_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")


def parse_url(url: str) -> tuple[str, int | None]:
    """pymavlink device string and serial baud (None for sockets) from our URL.

    ``udpin:H:P``, ``udpout:H:P``, ``tcp:H:P``, ``tcpin:H:P`` go to pymavlink as
    they are; ``serial:/dev/ttyACM0:115200``, ``/dev/ttyACM0`` or
    ``/dev/ttyUSB0,57600`` open a serial port (default 115200 baud).

    Raises:
        LinkError: an unknown scheme.
    """
    serial = url[len("serial:") :] if url.startswith("serial:") else url if url.startswith(("/dev/", "COM")) else None
    if serial is not None:
        dev, _, baud = serial.replace(",", ":").rpartition(":")
        return (dev, int(baud)) if baud.isdigit() and dev else (serial, 115200)
    if url.split(":", 1)[0] not in _SCHEMES:
        raise LinkError(
            f"mavlink URL {url!r}: expected udpin:|udpout:|tcp:|tcpin:HOST:PORT, serial:DEV[:BAUD] or /dev/DEV[:BAUD]"
        )
    return url, None


def _next_frame_is_whole(data: bytes | bytearray, start: int = 0) -> bool:
    """True unless ``data[start:]`` starts with a MAVLink frame that it does not hold to its end.

    pymavlink parses one frame at a time from the front: a byte that is not a start marker is
    one BAD_DATA, a frame is taken whole (good or bad CRC) once its declared length is there, and
    a frame shorter than that makes it wait for, and glue on, the next bytes. Only the next
    frame counts: a later marker in the same bytes is not reached until this one is used.
    """
    left = len(data) - start
    if left <= 0:
        return True
    marker = data[start]
    if marker == 0xFD:  # v2: 10-byte header + payload + CRC (+13 signature)
        return left >= 3 and left >= 12 + data[start + 1] + (13 if data[start + 2] & 0x01 else 0)
    if marker == 0xFE:  # v1: 6-byte header + payload + CRC
        return left >= 2 and left >= 8 + data[start + 1]
    return True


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

    def __init__(
        self,
        url: str,
        source_system: int,
        source_component: int,
        signing_key: bytes | None = None,
        allow_unsigned_ids: Iterable[int] = (),
        tlog_path: str | Path | None = None,
    ) -> None:
        device, baud = parse_url(url)
        try:
            kwargs: dict[str, Any] = {"source_system": source_system, "source_component": source_component}
            if baud is not None:
                kwargs["baud"] = baud
            self._conn = mavlink_connection(device, **kwargs)
        except (OSError, ValueError) as err:
            raise LinkError(f"mavlink URL {url!r}: {err}") from None
        self._lock = threading.Lock()
        self._udp = isinstance(self._conn, mavutil().mavudp)
        self.partial_frames_dropped = 0
        self.peer_closed = False
        if isinstance(self._conn, mavutil().mavtcp):  # pymavlink prints on every read after a TCP close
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
            msg = self._recv_udp() if self._udp else self._conn.recv_msg()
            if msg is not None and self.tlog is not None and msg.get_type() != "BAD_DATA":
                self.tlog.write_message(msg)
        return msg

    def _recv_udp(self) -> Any:
        """pymavlink's ``recv_msg`` for UDP, keeping datagram boundaries (a frame never spans two).

        pymavlink reads a datagram on every call and appends it to what is buffered, so bytes of
        a truncated frame swallow the next datagram's first message. Here a new datagram is read
        only once the buffer is used up, and a truncated frame at the front of the buffer is junk:
        it is dropped (counted in ``partial_frames_dropped``). Several whole frames in one
        datagram are parsed one per call.
        """
        conn = self._conn
        conn.pre_message()
        while True:
            mav = conn.mav
            if mav.buf_len() and not _next_frame_is_whole(mav.buf, mav.buf_index):
                mav.buf, mav.buf_index = bytearray(), 0
                mav.expected_length = A.HEADER_LEN_V1 + 2  # as pymavlink starts a frame
                self.partial_frames_dropped += 1
            data = b""
            if not mav.buf_len():
                data = conn.recv()
                if not data:
                    return None
                if conn.first_byte:
                    conn.auto_mavlink_version(data)
            msg = mav.parse_char(data)
            if msg:
                conn.post_message(msg)
                return msg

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
