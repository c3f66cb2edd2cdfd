"""Start a ``sim-vehicle`` process on a free loopback port, and talk to its admin queryable.

Used by the experiment, the benchmarks, the embedded default and the tests, so
there is one way of launching the simulator: ``python -m sim_vehicle.cli`` with
the same interpreter, waiting for its ``sim-vehicle ready`` line, stopped with
SIGTERM (SIGKILL after a grace period) so no process is left behind.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

from drivers.host.ports import free_endpoint
from drivers.zenoh.sim_admin import sim_admin  # noqa: F401 - re-exported for the tools and tests

READY_MARK = "sim-vehicle ready"


class SimProcess:
    """A simulated vehicle in its own process.

    Args:
        vehicle: preset name or TOML path.
        scenario: scenario name or TOML path.
        vehicle_id: zenoh namespace id.
        seed: RNG seed.
        lockstep: start in lockstep mode.
        endpoint: zenoh endpoint to listen on (default: a free loopback port).
        extra_args: more ``sim-vehicle`` arguments (e.g. ``["--mavlink", URL]``).
        ready_timeout_s: how long to wait for the ready line.
        output_path: after the ready line, the simulator's output is copied there
            (default: kept in ``output``, last 200 lines) so its pipe never fills up.
    """

    def __init__(
        self,
        vehicle: str = "leonard",
        scenario: str = "nominal",
        vehicle_id: str = "rov1",
        seed: int = 1,
        lockstep: bool = False,
        endpoint: str | None = None,
        extra_args: list[str] | None = None,
        ready_timeout_s: float = 30.0,
        output_path: Path | None = None,
    ) -> None:
        self.endpoint = endpoint or free_endpoint()
        self.vehicle_id = vehicle_id
        self.argv = [
            sys.executable,
            "-m",
            "sim_vehicle.cli",
            "--vehicle",
            vehicle,
            "--scenario",
            scenario,
            "--id",
            vehicle_id,
            "--seed",
            str(seed),
            "--listen",
            self.endpoint,
        ]
        if lockstep:
            self.argv.append("--lockstep")
        self.argv += extra_args or []
        self.ready_timeout_s = ready_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.output: deque[str] = deque(maxlen=200)
        self.output_path = output_path
        self.ready_line = ""
        """The simulator's ready line (its id, vehicle, scenario and endpoint), once started."""
        self._drainer: threading.Thread | None = None

    def start(self) -> SimProcess:
        """Launch and wait for the ready line; raises RuntimeError with the output on failure."""
        self.proc = subprocess.Popen(
            self.argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        deadline = time.monotonic() + self.ready_timeout_s
        assert self.proc.stdout is not None
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if ready:
                line = self.proc.stdout.readline()
                if line:
                    self.output.append(line.rstrip())
                    if READY_MARK in line:
                        self.ready_line = line.rstrip()
                        self._drainer = threading.Thread(target=self._drain, name="sim-output", daemon=True)
                        self._drainer.start()
                        return self
            if self.proc.poll() is not None:
                break
        self.stop()
        raise RuntimeError(f"sim-vehicle did not start ({' '.join(self.argv)}):\n" + "\n".join(list(self.output)[-20:]))

    def _drain(self) -> None:
        """Keep reading the simulator's output so a chatty simulator never blocks on its pipe."""
        assert self.proc is not None and self.proc.stdout is not None
        out = open(self.output_path, "a", encoding="utf-8") if self.output_path else None
        try:
            for line in self.proc.stdout:
                self.output.append(line.rstrip())
                if out is not None:
                    out.write(line)
                    out.flush()
        except (ValueError, OSError):  # the pipe was closed by stop()
            pass
        finally:
            if out is not None:
                out.close()

    def kill(self) -> None:
        """SIGKILL (for link-loss tests)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)

    def stop(self, grace_s: float = 5.0) -> int | None:
        """SIGTERM, wait, then SIGKILL; returns the exit code (its last output read into ``output``)."""
        code = stop_process(self.proc, grace_s)
        if self._drainer is not None:
            self._drainer.join(timeout=2.0)  # the pipe is at its end once the process has exited
        if self.proc is not None and self.proc.stdout is not None:
            self.proc.stdout.close()
        return code

    def __enter__(self) -> SimProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def stop_process(proc: subprocess.Popen[Any] | None, grace_s: float = 5.0) -> int | None:
    """SIGTERM, wait up to ``grace_s``, SIGKILL fallback; returns the exit code (None if never started)."""
    if proc is None:
        return None
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)
    return proc.returncode
