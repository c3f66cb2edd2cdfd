"""Progress of long work: a ``rich`` bar with ETA on a terminal, plain periodic lines otherwise.

Used by the experiment and the study (through ``pool.run_parallel``, on this
machine's cores or a Dask cluster's workers), tuning, identification flights and
the benchmarks. On a terminal (the stream's
``isatty``) it draws ``rich``'s bar (rich comes with Textual): description,
bar, done/total, elapsed, ETA. Otherwise (a log file, CI) it writes one line
every ``line_every_s`` of wall time and one at the end, e.g.
``experiment: 40/160 runs (25%), 1m12s elapsed, ETA 3m36s``.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any, TextIO


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class Progress:
    """Done/total with elapsed time and ETA: a rich bar on a terminal, periodic lines otherwise.

    Args:
        label: what is being done ("experiment").
        total: number of units (runs).
        unit: their name in the lines.
        stream: where to write (default standard error).
        line_every_s: wall time between plain lines when not on a terminal.
    """

    def __init__(
        self, label: str, total: int, unit: str = "runs", stream: TextIO | None = None, line_every_s: float = 15.0
    ) -> None:
        self.label, self.total, self.unit = label, total, unit
        self.stream = stream or sys.stderr
        self.line_every_s = line_every_s
        self.done = 0
        self._lined = 0
        self.t0 = time.monotonic()
        self._next_line = self.t0 + line_every_s
        self._rich: Any = None
        self._task: Any = None
        if self.stream.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
            from rich.progress import Progress as RichProgress

            self._rich = RichProgress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=Console(file=self.stream),
                transient=False,
            )
            self._rich.start()
            self._task = self._rich.add_task(f"{label} ({unit})", total=total)

    def line(self) -> str:
        """The plain progress line now."""
        elapsed = time.monotonic() - self.t0
        pct = 100.0 * self.done / self.total if self.total else 100.0
        eta = elapsed * (self.total - self.done) / self.done if self.done else float("nan")
        eta_text = _clock(eta) if eta == eta else "?"
        return (
            f"{self.label}: {self.done}/{self.total} {self.unit} ({pct:.0f}%), "
            f"{_clock(elapsed)} elapsed, ETA {eta_text}"
        )

    def advance(self, n: int = 1) -> None:
        """``n`` more units done."""
        self.done += n
        if self._rich is not None:
            self._rich.update(self._task, advance=n)
            return
        now = time.monotonic()
        if now >= self._next_line or self.done >= self.total:
            self._next_line = now + self.line_every_s
            self._write_line()

    def _write_line(self) -> None:
        self._lined = self.done
        self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        """Stop the bar (it stays on screen, complete or not); off a terminal, a last line if the
        previous one is out of date."""
        if self._rich is None and self._lined != self.done:
            self._write_line()
        if self._rich is not None:
            self._rich.stop()
            self._rich = None

    def set(self, done: float) -> None:
        """Set the units done so far (e.g. seconds flown of a flight); never goes back."""
        step = int(round(min(done, self.total))) - self.done
        if step > 0:
            self.advance(step)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FollowLoop:
    """Progress of a control loop's run, from its status stream (``groundstation.client``).

    For a command that runs the loop for ``duration_s`` of loop time in this
    process (``identify --fly``): a client on the loop's own ``--listen``
    endpoint follows the status's ``t_s``. If the client cannot connect, the
    run goes on without progress.

    Args:
        label: the progress label.
        vehicle_id: the loop's ``--id``.
        endpoints: the loop's ``--listen`` endpoints.
        duration_s: loop time the run lasts, s.
    """

    def __init__(self, label: str, vehicle_id: str, endpoints: list[str], duration_s: float) -> None:
        self.progress = Progress(label, max(1, int(round(duration_s))), "s flown")
        self._client: Any = None
        try:
            from groundstation.client import LoopClient

            client = LoopClient(vehicle_id, endpoints)
            client.set_listeners(lambda s: self.progress.set(float(s.get("t_s") or 0.0)), None)
            self._client = client
            threading.Thread(target=self._open, name="follow-loop", daemon=True).start()
        except Exception:  # no progress is no reason to stop the run
            self._client = None

    def _open(self) -> None:
        try:
            if self._client is not None:
                self._client.open(wait_s=30.0)
        except Exception:
            pass

    def close(self) -> None:
        """Stop following; close the bar."""
        if self._client is not None:
            self._client.close()
            self._client = None
        self.progress.close()

    def __enter__(self) -> FollowLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
