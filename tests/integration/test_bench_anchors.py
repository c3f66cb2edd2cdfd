"""The bench's anchors and interleaved cells against the real parts (echo processes, the simulator, the
TUI on a pseudo-terminal): their structure and counts. Speed is the bench's output, never asserted."""

from __future__ import annotations

import os

import pytest

from groundstation.bench.anchors import bare_loop, cpu_work, udp_rtt, zenoh_rtt
from groundstation.bench.loop_lateness import interleaved
from groundstation.core import jit

pytestmark = pytest.mark.slow


def test_bare_loop_counts_every_tick_and_keeps_its_samples() -> None:
    cell = bare_loop(200.0, 0.2, keep_samples=True)
    assert cell["ticks"] + cell["missed"] >= 30  # 40 deadlines; a stall may skip some
    assert len(cell["samples"]) == cell["ticks"]
    assert 0.0 <= cell["p50_late_us"] <= cell["p99_late_us"] <= cell["max_late_us"]


def test_cpu_work_times_each_run() -> None:
    w = cpu_work(repeats=5)
    assert w["n"] == 5 and 0.0 < w["p50"] <= w["max"]


def test_zenoh_round_trip_through_an_echo_process() -> None:
    rtt = zenoh_rtt(n=30)
    assert rtt["n"] == 30 and 0.0 < rtt["p50"] <= rtt["p99"] <= rtt["max"]


def test_paced_zenoh_round_trip_waits_between_messages() -> None:
    import time

    t0 = time.monotonic()
    rtt = zenoh_rtt(n=30, gap_s=0.01)
    assert rtt["n"] == 30 and 0.0 < rtt["p50"] <= rtt["p99"] <= rtt["max"]
    assert time.monotonic() - t0 >= 80 * 0.01  # warm-up and counted messages, each after the gap


def test_the_responder_anchor_answers_the_shipped_simulator_in_lockstep() -> None:
    from groundstation.bench.anchors import zenoh_responder

    out = zenoh_responder(0.5)
    assert out["n"] > 10 and 0.0 < out["p50"] <= out["p99"] <= out["max"]


def test_mavlink_udp_round_trip_through_an_echo_process() -> None:
    rtt = udp_rtt(n=30)
    assert rtt["n"] >= 25 and 0.0 < rtt["p50"] <= rtt["max"]  # UDP: a datagram may be lost


def test_loop_and_bare_loop_interleaved_with_the_simulator() -> None:
    cell = interleaved(100.0, 0.6, rounds=2)
    assert len(cell["rounds"]) == 2
    for side in ("loop", "bare"):
        assert cell[side]["cells"] == 2
        assert cell[side]["ticks"] + cell[side]["missed"] >= 40  # 2 x 30 deadlines
        assert all("samples" not in r[side] for r in cell["rounds"])
    assert set(cell["ratio"]) == {"p50", "p99", "max", "missed_minus_bare"}


def test_tui_beside_the_loop_cells_and_memory() -> None:
    from groundstation.bench.tui_cost import CONFIGS, bench_tui

    out = bench_tui(cell_s=0.5, rounds=1, memory_s=0.5)
    for config in CONFIGS:
        assert out[config]["ticks"] + out[config]["missed"] >= 30, config
    for config in ("tui_plain", "tui_prio"):
        # the TUI ran and drew on its terminal; its CPU share is read in clock ticks (10 ms), and a TUI at
        # nice +10 on a loaded machine may get none of a 0.5 s cell (read 0.0 twice in a loaded run)
        assert out[config]["tui_cpu_share"] >= 0.0
        assert out["rounds"][0][config]["tui_bytes"] > 1000
    assert set(out["ratio"]) == {
        "loop_p99_with_vs_without_tui_plain",
        "loop_p99_with_vs_without_tui_prio",
        "loop_p99_with_tui_prio_vs_plain",
    }
    for proc in ("loop", "sim", "tui"):
        assert out["memory"][proc]["end_mb"] > 10.0


def test_bench_json_holds_every_figure_beside_its_anchor(tmp_path) -> None:
    import json
    import subprocess
    import sys

    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation.cli",
            "bench",
            "--quick",
            "--loop-seconds",
            "0.3",
            "--rounds",
            "1",
            "--no-tui",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    bench = json.loads((tmp_path / "bench.json").read_text())
    assert {"cpu", "cores", "loadavg", "loadavg_end", "python", "packages", "cpu_shares"} <= set(bench["machine"])
    for rate in ("100", "500", "1000", "1000_spin200us"):
        assert {"p50_late_us", "p99_late_us", "max_late_us", "missed", "ticks", "bare", "ratio"} <= set(
            bench["loop"][rate]
        )
        assert bench["anchors"]["bare_loop"][rate] == bench["loop"][rate]["bare"]
        assert rate in bench["ratios"]["loop_p99_vs_bare"]
    assert {"p50", "p99"} <= set(bench["anchors"]["zenoh_rtt_us"]) and "p50" in bench["anchors"]["udp_rtt_us"]
    assert {"p50", "p99"} <= set(bench["ratios"]["zenoh_latency_vs_rtt"])
    zen = bench["latency_us"]["zenoh"]
    assert {"receive", "compute", "send", "after_send"} <= set(zen["hops"])
    assert zen["hops"]["compute"]["p50"] > 0.0  # every lockstep tick was timed
    parts = zen["breakdown"]
    assert sum(parts[k]["p50_us"] for k in ("receive", "compute", "send", "outside_loop")) == pytest.approx(zen["p50"])
    assert {"p50", "p99", "gap_us"} <= set(zen["zenoh_rtt_paced"]) and {"p50", "p99"} <= set(zen["ratio_paced"])
    assert set(bench["ratios"]["zenoh_latency_parts_vs_rtt_p50"]) == {"receive", "compute", "send", "outside_loop"}
    assert bench["anchors"]["zenoh_responder_us"] == zen["responder"] and zen["responder"]["p50"] > 0.0
    assert {"p50", "p99"} <= set(bench["ratios"]["zenoh_latency_vs_responder"])
    from drivers.host.realtime import CPU_DMA_LATENCY

    assert set(bench["anchors"]["work_after_sleep_us"]["without"]) == {"0", "300", "1000", "5000"}
    if "cpu_dma_latency=0us" in bench["tuning"]:  # held for the run, released for one more pair
        assert set(bench["anchors"]["work_after_sleep_us"]["held"]) == {"0", "300", "1000", "5000"}
        assert {"p50", "p99"} <= set(zen["without_wakeup_request"]["with_over_without"])
        assert {"p50", "p99"} <= set(bench["ratios"]["zenoh_latency_with_over_without_wakeup_request"])
    else:
        assert "without_wakeup_request" not in zen and not os.access(CPU_DMA_LATENCY, os.W_OK)
    assert {"p50", "p99"} <= set(bench["ratios"]["mavlink_latency_vs_udp_rtt"])
    mav = bench["latency_us"]["mavlink_udp"]
    assert {"p50", "p99", "gap_us"} <= set(mav["udp_rtt_paced"]) and {"p50", "p99"} <= set(mav["ratio_paced"])
    assert {"inproc_loop_vs_plant", "lockstep_loop_vs_minimal_client", "inproc_vs_python"} <= set(
        bench["ratios"]["rtf"]
    )
    assert bench["rtf"]["inproc_python"] > 0.0 and bench["rtf"]["kernels"] in ("python", jit.BACKEND)
    assert set(bench["ratios"]["step_p50_vs_cpu_work"]) == set(bench["step_us"])
    for axes in ("z", "all"):
        for backend in ("compiled", "python"):
            assert bench["tick_us"][backend][axes]["compute"]["p50"] > 0.0
        assert set(bench["ratios"]["tick_compiled_vs_python"][axes]) == {"compute", "whole"}
    assert set(bench["study_cpu_s"]["compiled"]) == {"pd", "rpd", "pid", "adrc"}
    load = bench["trajectory_load"]
    assert [r["realtime"] for r in load["runs"]] == [False, True] and set(load["worst"]) == {"normal", "realtime"}
    for run in load["runs"]:
        assert run["answer"]["ok"] and run["unloaded"]["ticks"] > 0 and run["loading"]["ticks"] > 0, run
    assert set(bench["ratios"]["trajectory_load_missed_minus_unloaded"]) == {"normal", "realtime"}
    assert not list(tmp_path.glob("*.csv"))  # the waypoint file is removed


def test_the_bench_loop_opens_its_session_as_run_realtime_does() -> None:
    """On a SCHED_FIFO bench thread, zenoh's threads of the loop's session start at the loop's other
    threads' priority (as ``groundstation run --realtime``), and the bench thread keeps its own policy.
    In a fresh process: zenoh's thread pools are per process, and this one already has them."""
    import json
    import subprocess
    import sys

    from drivers.host.ports import free_endpoint
    from drivers.host.realtime import LOOP_THREADS_PRIORITY
    from drivers.zenoh.session import open_session

    script = (
        "import json, os, sys\n"
        "from drivers.host.realtime import thread_policies\n"
        "from groundstation.runtime.timing import tune_process\n"
        "from groundstation.bench.loop_lateness import _session_as_run_realtime\n"
        "if 'SCHED_FIFO=50' not in tune_process(realtime=True):\n"
        "    print(json.dumps({'skip': 'SCHED_FIFO refused on this machine'})); sys.exit(0)\n"
        "mine = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority\n"
        "with _session_as_run_realtime(sys.argv[1]):\n"
        "    threads = thread_policies()\n"
        "    kept = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == mine\n"
        "print(json.dumps({'threads': threads, 'kept': kept}))\n"
    )
    endpoint = free_endpoint()
    with open_session(listen=[endpoint]):  # the simulator's side
        out = subprocess.run([sys.executable, "-c", script, endpoint], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    if "skip" in seen:
        pytest.skip(seen["skip"])
    zenoh = {
        n: v for n, v in seen["threads"].items() if n.split()[1].startswith(("rx-", "tx-", "net-", "acc-", "app-"))
    }
    reset = getattr(os, "SCHED_RESET_ON_FORK", 0)
    assert zenoh and all((v[0] & ~reset, v[1]) == (os.SCHED_FIFO, LOOP_THREADS_PRIORITY) for v in zenoh.values()), seen[
        "threads"
    ]
    assert seen["kept"] is True
