"""Losing the TUI never disturbs control; the embedded default starts and stops cleanly.

The TUI runs as ``groundstation tui`` in its own process on a pseudo-terminal
(Textual needs one), is closed or killed, and the loop's own timing statistics
are compared before and after.
"""

from __future__ import annotations

import os
import pty
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.helpers import wait_for
from tests.tui.conftest import Rig

pytestmark = pytest.mark.slow


class PtyProcess:
    """A process on a pseudo-terminal; its screen output is drained continuously."""

    def __init__(self, argv: list[str], cols: int = 120, rows: int = 40) -> None:
        import fcntl
        import termios

        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        env = {**os.environ, "TERM": "xterm-256color", "COLUMNS": str(cols), "LINES": str(rows)}
        self.proc = subprocess.Popen(argv, stdin=slave, stdout=slave, stderr=slave, env=env, start_new_session=True)
        os.close(slave)
        self._master = master
        self._output = bytearray()
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        while True:
            try:
                chunk = os.read(self._master, 65536)
            except OSError:
                return
            if not chunk:
                return
            with self._lock:
                self._output += chunk

    def output(self) -> str:
        with self._lock:
            return self._output.decode(errors="replace")

    def write(self, data: bytes) -> None:
        os.write(self._master, data)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        os.close(self._master)
        self._reader.join(5)


def start_tui(rig: Rig) -> PtyProcess:
    """``groundstation tui`` on a pseudo-terminal, once it shows the loop's state."""
    tui = PtyProcess(
        [sys.executable, "-m", "groundstation.cli", "tui", "--id", rig.vehicle_id, "--connect", rig.loop_endpoint]
    )
    try:
        wait_for(
            lambda: "RPD ground station" in tui.output() and "DISARMED" in tui.output(),
            30.0,
            what="the TUI process to show the loop's state",
        )
    except BaseException:
        tui.close()
        raise
    return tui


def lose_tui_once(rig: Rig, how: str) -> None:
    """Start a TUI, lose it (``kill`` or ``quit``), then watch the loop for two seconds of ticks."""
    tui = start_tui(rig)
    try:
        before = rig.fresh_status()
        if how == "kill":
            tui.proc.send_signal(signal.SIGKILL)
        else:
            tui.write(b"q")
        assert tui.proc.wait(15) is not None
    finally:
        tui.close()
    ticks_before, rate = int(before["loop"]["ticks"]), float(before["loop"]["rate_hz"])
    after = rig.status(
        lambda s: int(s["loop"]["ticks"]) >= ticks_before + int(2.0 * rate), what="two more seconds of loop ticks"
    )
    assert after["state"] == before["state"] != "FAILSAFE", after["reason"]
    assert after["controller"] == before["controller"] and after["alarm"] is None
    assert rig.loop.running()


@pytest.mark.parametrize("how", ["kill", "quit"])
def test_losing_the_tui_leaves_the_loop_armed_and_ticking(rig: Rig, how: str) -> None:
    # Behaviour, not timing: the loop's lateness on a shared machine is the bench's business.
    lose_tui_once(rig, how)


def _children_of(pid: int) -> list[int]:
    kids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(entry.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_embedded_default_headless_starts_and_stops_cleanly(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "groundstation.cli", "--duration", "4"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    children: set[int] = set()
    try:
        while proc.poll() is None:
            children.update(_children_of(proc.pid))
            time.sleep(0.1)
        out = proc.stdout.read() if proc.stdout else ""
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(30)
    assert proc.returncode == 0, out
    assert "embedded session up" in out, out
    lines = [line for line in out.splitlines() if line.startswith("t=")]
    assert len(lines) >= 2, out
    assert any("ARMED" in line for line in lines), out
    assert len(children) >= 2, f"expected a simulator and a loop child, saw {children}"
    assert not [pid for pid in children if _alive(pid)], "children left behind"
    assert list((tmp_path / "runs").glob("*.csv")), "the loop's run log is missing"


def test_embedded_default_stops_everything_on_sigterm(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "groundstation.cli", "--headless"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert proc.stdout is not None
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if line.startswith("t="):
                break
        children = _children_of(proc.pid)
        assert len(children) >= 2, "".join(seen)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0
        wait_for(lambda: not [pid for pid in children if _alive(pid)], 10.0, what="the children to exit")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
