"""The performance table of the docs from a ``bench.json``: ratios to the anchors first, absolute second.

``python -m groundstation.bench.table out/bench/bench.json`` prints the
Markdown (the table, then the machine it was measured on), so docs/development/benchmarks.md is
regenerated from a real run rather than typed.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any


def _x(v: Any, spec: str = ".2f") -> str:
    return "—" if not isinstance(v, (int, float)) else f"{format(v, spec)}×"


def _us(v: Any) -> str:
    return "—" if not isinstance(v, (int, float)) else f"{v:.0f}"


def rows(b: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """(figure, ratio to its anchor, absolute figure, absolute anchor) per row."""
    out: list[tuple[str, str, str, str]] = []
    for label in ("100", "500", "1000", "1000_spin200us"):
        c = b["loop"].get(label)
        if c is None:
            continue
        r, bare = c["ratio"], c["bare"]
        name = f"loop lateness at {label.replace('_spin200us', ' Hz, 200 µs spin')}" + (
            " Hz" if label.isdigit() else ""
        )
        out.append(
            (
                f"{name}: p50 / p99 / max; missed",
                f"{_x(r['p50'])} / {_x(r['p99'])} / {_x(r['max'])}; {r['missed_minus_bare']:+d} ticks",
                f"{_us(c['p50_late_us'])} / {_us(c['p99_late_us'])} / {_us(c['max_late_us'])} µs; "
                f"{c['missed']} missed of {c['ticks'] + c['missed']}",
                f"bare loop {_us(bare['p50_late_us'])} / {_us(bare['p99_late_us'])} / {_us(bare['max_late_us'])} µs; "
                f"{bare['missed']} missed",
            )
        )
    for key, name, anchor in (
        ("zenoh", "sample → command latency, zenoh (lockstep loop)", "zenoh_rtt"),
        ("mavlink_udp", "sample → command latency, MAVLink/UDP direct", "udp_rtt"),
    ):
        lat = b["latency_us"].get(key, {})
        if "ratio" not in lat:
            continue
        a = lat[anchor]
        out.append(
            (
                f"{name}: p50 / p99",
                f"{_x(lat['ratio']['p50'])} / {_x(lat['ratio']['p99'])}",
                f"{_us(lat['p50'])} / {_us(lat['p99'])} µs",
                f"bare {'zenoh' if key == 'zenoh' else 'pymavlink UDP'} round trip "
                f"{_us(a['p50'])} / {_us(a['p99'])} µs",
            )
        )
        paced = lat.get("zenoh_rtt_paced" if key == "zenoh" else "udp_rtt_paced")
        if paced and "ratio_paced" in lat:
            out.append(
                (
                    f"the same against a paced round trip ({paced['gap_us'] / 1e3:.1f} ms idle between messages, "
                    "as the product's)",
                    f"{_x(lat['ratio_paced']['p50'])} / {_x(lat['ratio_paced']['p99'])}",
                    f"{_us(lat['p50'])} / {_us(lat['p99'])} µs",
                    f"paced bare {'zenoh' if key == 'zenoh' else 'pymavlink UDP'} round trip "
                    f"{_us(paced['p50'])} / {_us(paced['p99'])} µs",
                )
            )
        resp = lat.get("responder")
        if resp and "ratio_vs_responder" in lat:
            rr = lat["ratio_vs_responder"]
            out.append(
                (
                    "the same against the simulator answered with no tick (`responder`)",
                    f"{_x(rr['p50'])} / {_x(rr['p99'])}",
                    f"{_us(lat['p50'])} / {_us(lat['p99'])} µs",
                    f"minimal responder {_us(resp['p50'])} / {_us(resp['p99'])} µs",
                )
            )
        off = lat.get("without_wakeup_request")
        if off:
            out.append(
                (
                    "the same with the wake-up request released (one more pair, same run)",
                    f"{_x(off['ratio']['p50'])} / {_x(off['ratio']['p99'])} of its round trip",
                    f"{_us(off['p50'])} / {_us(off['p99'])} µs",
                    f"bare zenoh round trip {_us(off['zenoh_rtt']['p50'])} / {_us(off['zenoh_rtt']['p99'])} µs",
                )
            )
        parts = lat.get("breakdown")
        if parts:
            names = ("receive", "compute", "send", "outside_loop")
            out.append(
                (
                    "… p50 split: loop receive (decode) / compute / send (encode, put) / outside the loop",
                    " / ".join(_x(parts[k]["vs_rtt_p50"]) for k in names) + " of the round trip's p50",
                    " / ".join(_us(parts[k]["p50_us"]) for k in names) + " µs",
                    "—",
                )
            )
        elif "loop_tick" in lat:
            h, t = lat["loop_handoff"], lat["loop_tick"]
            out.append(
                (
                    "… of it in the loop: hand-off from zenoh's thread / the tick, p50 (p99)",
                    f"{_x(h['p50'] / a['p50'])} / {_x(t['p50'] / a['p50'])} of the round trip's p50",
                    f"{_us(h['p50'])} ({_us(h['p99'])}) / {_us(t['p50'])} ({_us(t['p99'])}) µs",
                    "—",
                )
            )
    sleep = b["anchors"].get("work_after_sleep_us")
    if sleep:
        gaps = ("0", "300", "1000", "5000")
        held = sleep.get("held")
        out.append(
            (
                "one telemetry decode after a sleep of 0 / 0.3 / 1 / 5 ms" + (", wake-up request held" if held else ""),
                " / ".join(_x(held[g] / held["0"]) for g in gaps) + " of back to back" if held else "—",
                (" / ".join(_us(held[g]) for g in gaps) + " µs") if held else "—",
                "without the request: " + " / ".join(f"{sleep['without'][g]:.1f}" for g in gaps) + " µs",
            )
        )
    steps, cpu = b["step_us"], b["anchors"]["cpu_work_us"]["p50"]
    r = b["ratios"]["step_p50_vs_cpu_work"]
    out.append(
        (
            "controller step p50: pd / rpd 1-DOF / rpd 6-DOF",
            f"{_x(r['pd_1dof'], '.3f')} / {_x(r['rpd_1dof'], '.3f')} / {_x(r['rpd_6dof'], '.3f')}",
            f"{steps['pd_1dof']['p50']:.1f} / {steps['rpd_1dof']['p50']:.1f} / {steps['rpd_6dof']['p50']:.1f} µs",
            f"fixed pure-Python work {cpu:.0f} µs",
        )
    )
    rtf, rr = b["rtf"], b["ratios"]["rtf"]
    out.append(
        (
            "real-time factor, the loop on the in-process simulator",
            _x(rr["inproc_loop_vs_plant"]),
            f"{rtf['inproc_loop']:.1f}×",
            f"the simulator alone (6-DOF, 1 kHz RK4) {rtf['inproc']:.1f}×",
        )
    )
    if rtf.get("inproc_python"):
        out.append(
            (
                f"real-time factor, the simulator alone, stepping by {rtf.get('kernels', '?')}",
                _x(rr["inproc_vs_python"]),
                f"{rtf['inproc']:.1f}×",
                f"the same, pure Python (GROUNDSTATION_JIT=0) {rtf['inproc_python']:.1f}×",
            )
        )
    out.append(
        (
            "real-time factor, the loop in lockstep over zenoh",
            _x(rr["lockstep_loop_vs_minimal_client"]),
            f"{rtf['lockstep_loop_zenoh']:.1f}×",
            f"a minimal client in lockstep {rtf['lockstep_zenoh']:.1f}×",
        )
    )
    tui = b.get("tui")
    if tui:
        t = tui["ratio"]
        out.append(
            (
                "loop p99 at 100 Hz with the TUI / without, priorities as embedded now",
                _x(t["loop_p99_with_vs_without_tui_prio"]),
                f"{_us(tui['tui_prio']['p99_late_us'])} µs with, {_us(tui['none_prio']['p99_late_us'])} µs without",
                f"TUI CPU {100 * tui['tui_prio'].get('tui_cpu_share', float('nan')):.1f} % of a core",
            )
        )
        out.append(
            (
                "the same, both on the normal scheduler (embedded before issue 14)",
                _x(t["loop_p99_with_vs_without_tui_plain"]),
                f"{_us(tui['tui_plain']['p99_late_us'])} µs with, {_us(tui['none_plain']['p99_late_us'])} µs without",
                f"TUI CPU {100 * tui['tui_plain'].get('tui_cpu_share', float('nan')):.1f} % of a core",
            )
        )
    mem = b.get("memory")
    if mem:
        out.append(
            (
                f"resident memory after {mem['seconds']:.0f} s: loop / simulator / TUI",
                "growth " + " / ".join(f"{mem[k]['growth_mb']:+.1f}" for k in ("loop", "sim", "tui")) + " MB",
                " / ".join(f"{mem[k]['end_mb']:.0f}" for k in ("loop", "sim", "tui")) + " MB",
                "—",
            )
        )
    return out


def machine_line(b: dict[str, Any]) -> str:
    """Where and how busy: CPU, cores, load at start and end, steal, Python, tuning."""
    m = b["machine"]
    shares = m.get("cpu_shares", {})
    steal = (
        f", steal {100 * shares['steal']:.0f} % and idle {100 * shares.get('idle', 0):.0f} % of CPU time"
        if "steal" in shares
        else ""
    )
    return (
        f"{m['cpu']}, {m['cores']} cores, load average {m['loadavg'][0]:.1f} at start and "
        f"{m.get('loadavg_end', [float('nan')])[0]:.1f} at end{steal}; Python {m['python']}, "
        f"zenoh {m['packages'].get('eclipse-zenoh')}, pymavlink {m['packages'].get('pymavlink')}, "
        f"textual {m['packages'].get('textual')}; tuning {','.join(b.get('tuning', [])) or 'none'}"
    )


def markdown(b: dict[str, Any]) -> str:
    """The table and the machine line."""
    lines = ["| figure | ratio to its anchor | absolute | anchor (same run) |", "|---|---|---|---|"]
    lines += [f"| {a} | {r} | {v} | {an} |" for a, r, v, an in rows(b)]
    return "\n".join(lines) + f"\n\nMachine: {machine_line(b)}.\n"


if __name__ == "__main__":
    print(markdown(json.loads(Path(sys.argv[1] if len(sys.argv) > 1 else "out/bench/bench.json").read_text())))
