"""The control loop's lateness against the bare loop, interleaved in one run (``bench.json`` ``loop``).

For each rate the bench alternates a *figure* cell (the real control loop, RPD on
``hold:0.3``, against a real-time simulator process over zenoh) and an *anchor*
cell (``anchors.bare_loop``: the same ``Ticker`` with an empty tick, while the
same simulator keeps running beside it), ``rounds`` times: F A F A ... so a change
of machine load hits both. The loop's threads are scheduled as ``groundstation
run --realtime`` schedules them (``_session_as_run_realtime``). Percentiles are over each side's pooled ticks; missed
ticks and tick counts are summed. ``ratio`` is figure / anchor (p50, p99, max)
and ``missed_minus_bare`` the extra missed ticks. Each figure cell starts after
``WARMUP_S`` of uncounted ticks.

Percentile ratios of a few microseconds are noisy: read them with the absolute
figures beside them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from drivers.host.realtime import LOOP_THREADS_PRIORITY, inherited_fifo, set_thread_policy, thread_policy
from drivers.zenoh.link import ZenohLink
from drivers.zenoh.session import open_session
from groundstation.bench.anchors import bare_loop
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.core.percentiles import percentile
from groundstation.launch.sim_process import SimProcess
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.timing import LatenessStats, freeze_gc

LATENESS_KEYS = ("p50_late_us", "p99_late_us", "max_late_us")
WARMUP_S = 1.0
"""Loop time run, uncounted, after arming (the simulator and the link settle) before a figure cell."""


def pool(cells: list[dict[str, Any]]) -> dict[str, Any]:
    """One figure from interleaved cells that kept their ``samples``: percentiles over the pooled
    ticks, the largest max, missed and ticks summed, ``cells`` the number pooled."""
    pooled = [x for c in cells for x in c.get("samples", ())]
    return {
        "p50_late_us": percentile(pooled, 50),
        "p99_late_us": percentile(pooled, 99),
        "max_late_us": max((c["max_late_us"] for c in cells), default=0.0),
        "missed": sum(c["missed"] for c in cells),
        "ticks": sum(c["ticks"] for c in cells),
        "cells": len(cells),
    }


def lateness_ratio(figure: dict[str, Any], anchor: dict[str, Any]) -> dict[str, Any]:
    """figure / anchor for p50, p99 and max lateness (None where the anchor is 0), and the
    missed ticks the figure has beyond the anchor's."""
    out: dict[str, Any] = {}
    for key in LATENESS_KEYS:
        a = anchor[key]
        out[key.replace("_late_us", "")] = figure[key] / a if a > 0 else None
    out["missed_minus_bare"] = figure["missed"] - anchor["missed"]
    return out


def strip_samples(cell: dict[str, Any]) -> dict[str, Any]:
    """A cell without its raw samples (what ``bench.json`` keeps per cell)."""
    return {k: v for k, v in cell.items() if k != "samples"}


@contextmanager
def armed_loop(rate_hz: float, spin_us: float = 0.0, axes: str = "z") -> Iterator[ControlLoop]:
    """RPD on leonard at ``rate_hz`` on ``axes``, armed, against a real-time simulator process over zenoh
    (holding 0.3 m); the simulator, session and link are closed on exit."""
    params = load_vehicle("leonard")
    make, names = controller_factory(params, "leonard", None)
    with SimProcess(vehicle_id="bench", seed=1) as sim, _session_as_run_realtime(sim.endpoint) as session:
        link = ZenohLink("bench", session=session)
        try:
            cfg = LoopConfig(
                rate_hz=rate_hz,
                controller="rpd",
                controllers=names,
                trajectory="hold:0.3",
                vehicle_id="bench",
                spin_us=spin_us,
                axes=axes,
            )
            loop = ControlLoop(link, params, make, cfg)
            ok, reason = loop.arm_when_ready(10.0)
            if not ok:
                raise RuntimeError(f"bench loop {rate_hz:g} Hz: could not arm: {reason}")
            yield loop
        finally:
            link.close()


@contextmanager
def _session_as_run_realtime(endpoint: str) -> Iterator[Any]:
    """The loop's zenoh session opened as ``groundstation run --realtime`` opens it: when this thread
    is on SCHED_FIFO (the bench's ``tune_process``), zenoh's threads, which decode each sample
    holding the GIL, start at ``LOOP_THREADS_PRIORITY`` (``drivers.host.realtime``) instead of on the
    normal scheduler, where the machine's load could preempt them with the GIL held and stop the
    tick (a priority inversion the product does not have). The thread keeps its own policy."""
    policy = thread_policy()
    if policy is not None and policy[0] & ~getattr(os, "SCHED_RESET_ON_FORK", 0) == getattr(os, "SCHED_FIFO", -1):
        inherited_fifo(LOOP_THREADS_PRIORITY)
    try:
        session = open_session(connect=[endpoint])
    finally:
        set_thread_policy(policy)
    with session:
        yield session


def loop_and_bare(
    rate_hz: float, seconds: float, spin_us: float = 0.0, axes: str = "z"
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One round: the control loop at ``rate_hz`` on ``axes`` for ``seconds`` against a real-time
    simulator, then the bare loop on the same ticker for ``seconds`` with that simulator still
    running. Returns (figure cell, anchor cell), both with ``samples``."""
    with armed_loop(rate_hz, spin_us, axes) as loop:
        freeze_gc()
        loop.run(loop.t_s + WARMUP_S)
        loop.stats = LatenessStats(window=int(rate_hz * seconds) + 16)
        s = loop.run(loop.t_s + seconds)
        figure = {
            "p50_late_us": s.p50_late_us,
            "p99_late_us": s.p99_late_us,
            "max_late_us": s.max_late_us,
            "missed": s.missed,
            "ticks": s.ticks,
            "samples": loop.stats.samples(),
        }
        loop.finish()
        anchor = bare_loop(rate_hz, seconds, spin_us, keep_samples=True)
    return figure, anchor


def interleaved(
    rate_hz: float,
    seconds: float,
    rounds: int,
    spin_us: float = 0.0,
    axes: str = "z",
    one_round: Callable[..., tuple[dict[str, Any], dict[str, Any]]] = loop_and_bare,
) -> dict[str, Any]:
    """``rounds`` rounds of ``one_round`` (``seconds / rounds`` each side): ``{"loop": pooled figure,
    "bare": pooled anchor, "ratio": ..., "rounds": [per-round cells]}``."""
    cell_s = seconds / rounds
    figures, anchors = [], []
    for _ in range(rounds):
        f, a = one_round(rate_hz, cell_s, spin_us, axes)
        figures.append(f)
        anchors.append(a)
    fig, anc = pool(figures), pool(anchors)
    return {
        "loop": fig,
        "bare": anc,
        "ratio": lateness_ratio(fig, anc),
        "rounds": [{"loop": strip_samples(f), "bare": strip_samples(a)} for f, a in zip(figures, anchors)],
    }


def median_cells(cells: list[dict[str, Any]], keys: tuple[str, ...] = ("p50", "p99")) -> dict[str, Any]:
    """The median over interleaved cells of each of ``keys`` (figures only available as per-cell
    percentiles, e.g. latencies the simulator measured), and ``cells`` the number combined."""
    import statistics

    out: dict[str, Any] = {k: statistics.median(float(c[k]) for c in cells) for k in keys}
    out["cells"] = len(cells)
    return out


def ratios(figure: dict[str, Any], anchor: dict[str, Any], keys: tuple[str, ...] = ("p50", "p99")) -> dict[str, Any]:
    """figure / anchor for each of ``keys`` (None where the anchor is 0 or missing)."""
    out: dict[str, Any] = {}
    for k in keys:
        a, f = anchor.get(k), figure.get(k)
        out[k] = float(f) / float(a) if isinstance(a, (int, float)) and a > 0 and isinstance(f, (int, float)) else None
    return out
