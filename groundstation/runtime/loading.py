"""Loading trajectories away from the tick: a file is parsed in a worker process, the tick only swaps in a
reference that is ready.

A ``set_reference`` request may name a waypoint CSV of any size (a 23 MB file is
about 1.5 M rows). Parsing it on a thread of the loop process is not enough: the
thread holds CPython's interpreter lock for most of the parse, and the tick,
which needs the lock too, waited seconds for it (missed ticks, FAILSAFE). So
``TrajectoryLoader`` has one thread in this process and one worker process:

* the loop hands the loader a request (``submit``, never blocks) and collects the
  finished loads with ``ready()`` (never blocks), once per tick;
* the loader's thread parses a spec that names no file itself (``paper``,
  ``hold:0.3+heading:...``: bounded work) and sends a file's spec to the worker
  (``python -m groundstation.runtime.loading``, started on first use, on the
  normal scheduler at nice +10 however the loop is scheduled), which reads and
  parses it (``pose_profiles.parse_pose_trajectory``: numpy's reader, the rows
  kept as arrays, ``waypoint_table``);
* the worker hands the trajectory back as a pickle whose arrays travel out of
  band (pickle protocol 5) in a shared-memory file that this process maps
  read-only: receiving it copies nothing and takes the lock for microseconds,
  whatever the file's size.

A worker that dies is started again for the next load; its load is answered
with the reason. ``close`` stops the worker (a load in progress is dropped).
"""

from __future__ import annotations

import ctypes
import math
import mmap
import os
import pickle
import queue
import signal
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from typing import IO, Any

from drivers.host.realtime import set_thread_policy, thread_policy
from groundstation.control.reference.depth_profiles import TrajectoryError
from groundstation.control.reference.pose_profiles import PoseTrajectory, csv_path_of, parse_pose_trajectory

MAX_TRAJECTORY_BYTES = 64 * 1024 * 1024
"""Largest trajectory file accepted, bytes (a bound on the loader's time and memory)."""

WORKER_NICE = 10
"""Niceness the worker process takes: it yields the CPU to the loop process's threads."""

PR_SET_PDEATHSIG = 1
"""Linux prctl option: the signal a process gets when the thread that started it ends."""

_ALIGN = 64
"""Alignment of each array in the shared-memory file, bytes."""

_SHM_DIR = "/dev/shm"
"""Where the shared-memory files go (Linux tmpfs); elsewhere the temporary directory."""


@dataclass
class LoadedTrajectory:
    """A finished load: the request it answers, and the trajectory or why there is none."""

    request: Any
    spec: str
    trajectory: PoseTrajectory | None
    error: str = ""


def parse_spec(spec: str, turn_rate_rad_s: float) -> PoseTrajectory:
    """Parse a trajectory spec (file size bounded by ``MAX_TRAJECTORY_BYTES``).

    Raises:
        TrajectoryError: a bad spec, or a file too large; OSError: an unreadable file.
    """
    path = spec.split("+", 1)[0]
    if os.path.isfile(path) and os.path.getsize(path) > MAX_TRAJECTORY_BYTES:
        raise TrajectoryError(
            f"{path}: {os.path.getsize(path)} bytes, more than the {MAX_TRAJECTORY_BYTES} a trajectory file may have"
        )
    return parse_pose_trajectory(spec, turn_rate_rad_s)


def _reason(err: BaseException) -> str:
    """What a failed parse says to the operator."""
    if isinstance(err, (TrajectoryError, OSError, ValueError, UnicodeDecodeError)):
        return str(err)
    return f"{type(err).__name__}: {err}"  # never lose a request: answer it with the reason


class TrajectoryLoader:
    """Trajectory specs parsed in the order submitted, files in a worker process (module docstring).

    Args:
        turn_rate_deg_s: peak yaw rate of the specs' heading turns, deg/s.
    """

    def __init__(self, turn_rate_deg_s: float) -> None:
        self._turn_rate_rad_s = math.radians(turn_rate_deg_s)
        self._jobs: queue.SimpleQueue[tuple[Any, str] | None] = queue.SimpleQueue()
        self._done: queue.SimpleQueue[LoadedTrajectory] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._worker: _Worker | None = None
        self._closed = False
        self._policy = thread_policy()
        """The scheduling of the thread that made the loop (the loop's other threads': ``drivers.host.realtime``)."""
        self.pending = 0

    @property
    def worker_pid(self) -> int | None:
        """The worker process's pid while it runs (None before a file was loaded, or after ``close``)."""
        worker = self._worker
        if self._closed or worker is None:
            return None
        return worker.proc.pid if worker.alive() else None

    def submit(self, request: Any, spec: str) -> None:
        """Queue a load (returns at once; the result comes out of ``ready``)."""
        if self._thread is None:
            self._closed = False
            self._thread = threading.Thread(target=self._work, name="trajectory-loader", daemon=True)
            self._thread.start()
        self.pending += 1
        self._jobs.put((request, spec))

    def ready(self) -> list[LoadedTrajectory]:
        """Loads finished since the last call (never blocks; nothing to do, the common case, costs
        one comparison on the tick's path)."""
        if not self.pending:
            return []
        out: list[LoadedTrajectory] = []
        while True:
            try:
                out.append(self._done.get_nowait())
            except queue.Empty:
                self.pending -= len(out)
                return out

    def close(self) -> None:
        """Stop the loader's thread and its worker process, dropping a load in progress (idempotent;
        returns at once: the thread reaps the worker)."""
        self._closed = True
        if self._thread is not None:
            self._jobs.put(None)
            self._thread = None
        worker = self._worker
        if worker is not None:
            worker.kill()  # a read in progress on the loader's thread ends

    def _work(self) -> None:
        set_thread_policy(self._policy)
        while True:
            job = self._jobs.get()
            if job is None:
                worker, self._worker = self._worker, None
                if worker is not None:
                    worker.stop()
                return
            request, spec = job
            try:
                trajectory = self._parse(spec)
                result = LoadedTrajectory(request, spec, trajectory)
            except Exception as err:
                result = LoadedTrajectory(request, spec, None, _reason(err))
            self._done.put(result)

    def _parse(self, spec: str) -> PoseTrajectory:
        if csv_path_of(spec) is None:
            return parse_spec(spec, self._turn_rate_rad_s)  # no file: bounded work, done here
        worker = self._worker
        if worker is None or not worker.alive():
            if worker is not None:
                worker.stop()  # reap the one that died, close its pipes
            self._worker = worker = _Worker.start(self._policy)
        return worker.parse(spec, self._turn_rate_rad_s)


class _Worker:
    """The worker process and its pipes (this side of the protocol of ``serve``)."""

    def __init__(self, proc: subprocess.Popen[bytes]) -> None:
        self.proc = proc

    @staticmethod
    def start(policy: tuple[int, int] | None) -> _Worker:
        """Start ``python -m groundstation.runtime.loading`` from the normal scheduler (the caller's
        thread returns to ``policy`` after)."""
        set_thread_policy((getattr(os, "SCHED_OTHER", 0), 0))
        try:
            proc = subprocess.Popen(
                [sys.executable, "-m", "groundstation.runtime.loading", str(os.getpid())],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                close_fds=True,
            )
        except OSError as err:
            raise OSError(f"cannot start the trajectory loader process: {err}") from None
        finally:
            set_thread_policy(policy)
        return _Worker(proc)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def parse(self, spec: str, turn_rate_rad_s: float) -> PoseTrajectory:
        """The worker's parse of ``spec`` (raises what it raised, as a ``TrajectoryError`` with its reason)."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        try:
            write_frame(self.proc.stdin, pickle.dumps((spec, turn_rate_rad_s)))
        except OSError:
            raise TrajectoryError(f"{spec}: the trajectory loader process stopped ({self._exit()})") from None
        frame = read_frame(self.proc.stdout)
        if frame is None:
            raise TrajectoryError(f"{spec}: the trajectory loader process stopped ({self._exit()})")
        answer = pickle.loads(frame)
        if "error" in answer:
            raise TrajectoryError(answer["error"])
        buffers = map_buffers(answer["file"], answer["spans"]) if answer["file"] else []
        trajectory: PoseTrajectory = pickle.loads(answer["head"], buffers=buffers)
        return trajectory

    def _exit(self) -> str:
        code = self.proc.poll()
        return "still running" if code is None else f"exit status {code}"

    def kill(self) -> None:
        """End the process now (a parse in progress with it); any thread may call it."""
        try:
            self.proc.kill()
        except OSError:
            pass

    def stop(self) -> None:
        """``kill``, reap it and close the pipes (on the thread that uses them)."""
        self.kill()
        try:
            self.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            pass
        for pipe in (self.proc.stdin, self.proc.stdout):
            try:
                if pipe is not None:
                    pipe.close()
            except OSError:
                pass


def write_frame(f: IO[bytes], payload: bytes) -> None:
    """One message on a pipe: its length (8 bytes, little-endian), then the bytes."""
    f.write(len(payload).to_bytes(8, "little"))
    f.write(payload)
    f.flush()


def read_frame(f: IO[bytes]) -> bytes | None:
    """One message written by ``write_frame`` (None: the pipe closed first)."""
    head = f.read(8)
    if len(head) < 8:
        return None
    n = int.from_bytes(head, "little")
    data = f.read(n)
    return data if len(data) == n else None


def map_buffers(path: str, spans: list[tuple[int, int]]) -> list[memoryview]:
    """The out-of-band buffers of an answer: views of ``path`` mapped read-only (the file is
    removed at once; the mapping lives as long as the arrays that use it)."""
    try:
        with open(path, "rb") as f:
            mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    finally:
        try:
            os.unlink(path)
        except OSError:
            pass
    view = memoryview(mapped)
    return [view[o : o + n] for o, n in spans]


def share(trajectory: PoseTrajectory) -> dict[str, Any]:
    """The worker's answer: the trajectory pickled with its arrays out of band, the arrays in a
    shared-memory file (``file``, ``spans``: offset and length of each)."""
    buffers: list[pickle.PickleBuffer] = []
    head = pickle.dumps(trajectory, protocol=5, buffer_callback=buffers.append)
    if not buffers:
        return {"head": head, "file": None, "spans": []}
    folder = _SHM_DIR if os.path.isdir(_SHM_DIR) else tempfile.gettempdir()
    fd, path = tempfile.mkstemp(prefix="groundstation-trajectory-", dir=folder)
    spans, offset = [], 0
    try:
        with os.fdopen(fd, "wb") as f:
            for buf in buffers:
                raw = buf.raw()
                pad = -offset % _ALIGN
                f.write(b"\0" * pad)
                offset += pad
                f.write(raw)
                spans.append((offset, raw.nbytes))
                offset += raw.nbytes
    except BaseException:
        os.unlink(path)
        raise
    return {"head": head, "file": path, "spans": spans}


def serve(requests: IO[bytes], answers: IO[bytes]) -> None:
    """The worker: answer each (spec, turn rate) frame with ``share``'s answer or ``{"error": reason}``
    until ``requests`` closes. Files an answer named that the loop never took are removed."""
    left: str | None = None
    try:
        while (frame := read_frame(requests)) is not None:
            _remove(left)
            spec, turn_rate_rad_s = pickle.loads(frame)
            try:
                answer = share(parse_spec(spec, turn_rate_rad_s))
            except Exception as err:
                answer = {"error": _reason(err)}
            left = answer.get("file")
            write_frame(answers, pickle.dumps(answer))
    finally:
        _remove(left)


def _remove(path: str | None) -> None:
    if path is not None:
        try:
            os.unlink(path)
        except OSError:
            pass


def _yield_to_the_loop(parent_pid: int) -> None:
    """The worker's scheduling: normal, at ``WORKER_NICE`` (never the loop's real-time priority); on
    Linux it is killed when the loader's thread ends (the loop process too), even in a blocking read."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the loop went before the request above
        os._exit(0)
    try:
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    try:
        os.nice(WORKER_NICE)
    except (AttributeError, OSError):
        pass


def main() -> None:
    """``python -m groundstation.runtime.loading``: the worker on its standard input and output."""
    _yield_to_the_loop(int(sys.argv[1]) if len(sys.argv) > 1 else os.getppid())
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # anything printed goes to standard error, not the answers
    with answers:
        try:
            serve(sys.stdin.buffer, answers)
        except (BrokenPipeError, KeyboardInterrupt):
            pass


if __name__ == "__main__":
    main()
