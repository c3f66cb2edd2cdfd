"""The whole suite as ``make test`` runs it: the parallel part and the real-time part side by side.

The real-time tests (``tests/conftest.py`` ``REALTIME``: the ArduSub firmware, the CPU-load
test, sensor rates) run one at a time against clocks they do not own and take about half a
core; the rest runs on ``--workers`` pytest-xdist workers. Side by side, the suite takes
little longer than its parallel part alone. The parallel part prints as it runs; the
real-time part's output goes to ``--realtime-log`` and is printed when both are done. The
exit status is 0 only when both parts passed. Ctrl-C or SIGTERM stops both.

Usage: ``python -m tests.suite [--workers N] [--realtime-log PATH] [-- PYTEST_ARGS...]``
(``--workers 0``: the parallel part runs serially).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from pathlib import Path
from types import FrameType

DURATIONS = "--durations=25"
"""Each part ends with its slowest tests: where the suite's time goes."""


def _parts(workers: int, extra: list[str]) -> tuple[list[str], list[str]]:
    pytest = [sys.executable, "-m", "pytest"]
    parallel = [*pytest, *(["-n", str(workers), "--dist", "loadgroup"] if workers > 0 else [])]
    return (
        [*parallel, "-m", "not realtime", DURATIONS, *extra],
        [*pytest, "-m", "realtime", DURATIONS, *extra],
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.suite", description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2, help="xdist workers of the parallel part (0: serial)")
    ap.add_argument("--realtime-log", type=Path, default=Path(".venv/realtime-tests.log"))
    ap.add_argument("pytest_args", nargs="*", help="passed to both parts (after --)")
    args = ap.parse_args(argv)
    parallel_cmd, realtime_cmd = _parts(args.workers, args.pytest_args)
    args.realtime_log.parent.mkdir(parents=True, exist_ok=True)
    procs: list[subprocess.Popen[bytes]] = []

    def stop(signum: int, _frame: FrameType | None) -> None:
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT if signum == signal.SIGINT else signal.SIGTERM)
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    with open(args.realtime_log, "wb") as log:
        try:
            procs.append(subprocess.Popen(realtime_cmd, stdout=log, stderr=subprocess.STDOUT))
            procs.append(subprocess.Popen(parallel_cmd))
            realtime, parallel = procs
            parallel_code = parallel.wait()
            realtime_code = realtime.wait()
        finally:
            for proc in procs:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    print(f"\n---- the real-time part (one at a time, beside the parallel part: {args.realtime_log}) ----")
    sys.stdout.write(args.realtime_log.read_text(errors="replace"))
    print(f"parallel part: exit {parallel_code}; real-time part: exit {realtime_code}")
    return 0 if parallel_code == 0 and realtime_code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
