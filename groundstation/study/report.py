"""``groundstation study-report DIR``: the study's Markdown report from the results.json files under DIR.

Reads ``DIR/results.json`` or ``DIR/<vehicle>/results.json`` (one per
vehicle), ``DIR/table1/results.json`` (the paper's Table I with the shipped
gains, when the study flew it) and ``DIR/study.json`` (command, wall time,
machine), and writes ``DIR/report.md`` with, per vehicle:

* depth RMSE per class and controller, mean +- the 95 % interval's half-width, mm;
* the paired ratios PD/RPD, PID/RPD, ADRC/RPD of the mean RMSE with their
  BCa bootstrap 95 % intervals (``stats.paired_ratio``);
* thrust total variation and the heave command's power above 2 Hz;
* box plots of RMSE and of thrust variation per class over the seeds
  (``<vehicle>-rmse.png``, ``<vehicle>-thrust.png``);

then the study's goals checked one by one against these figures (met or not,
and by how much) and a short reading generated from the same numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from groundstation.analysis.classes import BUOYANCY_OR_FORCE

GOAL_PID_RATIO = 0.67
GOAL_PD_RATIO = 0.2
TABLE1_RPD = {"nominal": 0.00095, "disturbed": 0.0047}
TABLE1_PD_OVER_RPD = 17.0
STUDY_WALL_GOAL_S = 20 * 60


def find_results(root: Path) -> dict[str, dict[str, Any]]:
    """results.json of every vehicle under ``root`` (not Table I's), by vehicle name."""
    paths = [root / "results.json"] if (root / "results.json").exists() else sorted(root.glob("*/results.json"))
    out = {}
    for p in paths:
        if p.parent.name == "table1":
            continue
        res = json.loads(p.read_text())
        out[Path(res["vehicle"]).stem] = res
    return out


def _mm(x: float | None) -> str:
    return "—" if x is None else f"{x * 1e3:.2f}"


def _cell(st: Mapping[str, Any], scale: float = 1e3, digits: int = 2) -> str:
    if st.get("mean") is None:
        return "—"
    text = f"{st['mean'] * scale:.{digits}f}"
    ci = st.get("ci95")
    return text + (f" ± {(ci[1] - ci[0]) / 2 * scale:.{digits}f}" if ci else "")


def _ratio(r: Mapping[str, Any] | None) -> str:
    if not r or r.get("ratio") is None:
        return "—"
    ci = r.get("ci95")
    return f"{r['ratio']:.2f}" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "")


def _controllers(res: Mapping[str, Any]) -> list[str]:
    return list(res.get("controllers") or next(iter(res["cases"].values())))


def _name(c: str) -> str:
    return c.upper().replace("_ACCEL", "+accel")


def tables(res: Mapping[str, Any]) -> list[str]:
    """The Markdown tables of one vehicle."""
    ctrls = _controllers(res)
    lines = [
        "",
        "Depth RMSE against the true depth, mm (mean ± half-width of the 95 % interval over seeds):",
        "",
        "| class | " + " | ".join(_name(c) for c in ctrls) + " |",
        "|---|" + "---|" * len(ctrls),
    ]
    for case, per in res["cases"].items():
        lines.append(f"| {case} | " + " | ".join(_cell(per[c]["stats"]["rmse_z_m"]) for c in ctrls) + " |")
    for ref in ("rpd", "rpd_accel"):
        others = [c for c in ctrls if c != ref]
        if ref not in ctrls or not others:
            continue
        lines += [
            "",
            f"Ratio of mean RMSE to {_name(ref)}'s, paired by seed [BCa bootstrap 95 % interval] "
            f"(> 1: {_name(ref)} tracks better):",
            "",
            "| class | " + " | ".join(f"{_name(c)}/{_name(ref)}" for c in others) + " |",
            "|---|" + "---|" * len(others),
        ]
        for case in res["cases"]:
            r = res["ratios"].get(case, {})
            lines.append(
                f"| {case} | " + " | ".join(_ratio(r.get(f"{c}/{ref}", {}).get("rmse_z_m")) for c in others) + " |"
            )
    lines += [
        "",
        "Thrust total variation, N/s (all thrusters), and heave-command power above 2 Hz, N²:",
        "",
        "| class | "
        + " | ".join(f"{_name(c)} TV" for c in ctrls)
        + " | "
        + " | ".join(f"{_name(c)} HF" for c in ctrls)
        + " |",
        "|---|" + "---|" * (2 * len(ctrls)),
    ]
    for case, per in res["cases"].items():
        tv = [_cell(per[c]["stats"]["thrust_tv_n_per_s"], 1.0, 1) for c in ctrls]
        hf = [_cell(per[c]["stats"]["force_hf_power_n2"], 1.0, 2) for c in ctrls]
        lines.append(f"| {case} | " + " | ".join(tv + hf) + " |")
    failed = [
        f"{case}/{c} seed {seed}: {why}"
        for case, per in res["cases"].items()
        for c in ctrls
        for seed, why in per[c].get("failed", {}).items()
    ]
    if failed:
        lines += ["", f"Failed runs ({len(failed)}, left out of the statistics): " + "; ".join(failed)]
    return lines


def box_plots(res: Mapping[str, Any], out_dir: Path) -> list[Path]:
    """Box plots per class over the seeds: RMSE (mm) and thrust variation (N/s); returns the PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from groundstation.analysis.figures import COLOURS

    ctrls = _controllers(res)
    name = Path(res["vehicle"]).stem
    out = []
    for metric, scale, label, suffix, log in (
        ("rmse_z_m", 1e3, "depth RMSE [mm]", "rmse", True),
        ("thrust_tv_n_per_s", 1.0, "thrust TV [N/s]", "thrust", False),
    ):
        cases = list(res["cases"])
        cols = min(5, len(cases))
        rows = math.ceil(len(cases) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.8 * rows), squeeze=False, constrained_layout=True)
        for ax, case in zip(axes.flat, cases):
            per = res["cases"][case]
            data = [
                [v[metric] * scale for v in per[c]["per_seed"].values() if v.get(metric) is not None] for c in ctrls
            ]
            box = ax.boxplot(data, patch_artist=True, widths=0.6)
            ax.set_xticks(range(1, len(ctrls) + 1), [c.upper() for c in ctrls], fontsize=8)
            for patch, c in zip(box["boxes"], ctrls):
                patch.set_facecolor(COLOURS.get(c, "tab:gray"))
                patch.set_alpha(0.5)
            if log and any(x > 0 for d in data for x in d):  # a case none of whose runs flew has nothing to scale
                ax.set_yscale("log")
            ax.set_title(case, fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.set_ylabel(label, fontsize=8)
        for ax in list(axes.flat)[len(cases) :]:
            ax.axis("off")
        fig.suptitle(f"{name}: {label} per class, {len(res.get('seeds', [1]))} seeds")
        path = out_dir / f"{name}-{suffix}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        out.append(path)
    return out


def check_goals(
    by_vehicle: Mapping[str, Mapping[str, Any]], table1: Mapping[str, Any] | None, study: Mapping[str, Any] | None
) -> list[tuple[str, bool | None, str]]:
    """Each goal of the study: (goal, met? (None: not measured), the figures)."""
    goals: list[tuple[str, bool | None, str]] = []

    def rows(pair: str, metric: str, cases: Sequence[str] | None = None) -> list[tuple[str, str, dict]]:
        out = []
        for v, res in by_vehicle.items():
            for case, r in res["ratios"].items():
                if (cases is None or case.split("@")[0] in cases) and pair in r:
                    out.append((v, case, r[pair][metric]))
        return out

    pid = rows("pid/rpd", "rmse_z_m")
    if pid:
        bad = [
            (v, c, r)
            for v, c, r in pid
            if not (r["ratio"] and r["ratio"] >= 1 / GOAL_PID_RATIO and r["ci95"] and r["ci95"][0] > 1.0)
        ]
        worst = min(pid, key=lambda x: x[2]["ratio"] or 0)
        goals.append(
            (
                f"RPD mean RMSE ≤ {GOAL_PID_RATIO} × PID's in every class, the ratio's interval below 1",
                not bad,
                f"{len(pid) - len(bad)}/{len(pid)} (vehicle, class) pairs; fails: "
                + (", ".join(f"{v}/{c} RPD/PID = {1 / r['ratio']:.2f}" for v, c, r in bad) or "none")
                + f"; weakest {worst[0]}/{worst[1]} RPD/PID = {1 / worst[2]['ratio']:.2f}",
            )
        )
    pd = rows("pd/rpd", "rmse_z_m", BUOYANCY_OR_FORCE)
    if pd:
        bad = [(v, c, r) for v, c, r in pd if not (r["ratio"] and r["ratio"] >= 1 / GOAL_PD_RATIO)]
        goals.append(
            (
                f"RPD mean RMSE ≤ {GOAL_PD_RATIO} × PD's in every buoyancy/force class",
                not bad,
                f"{len(pd) - len(bad)}/{len(pd)} pairs; fails: "
                + (", ".join(f"{v}/{c} RPD/PD = {1 / r['ratio']:.3f}" for v, c, r in bad) or "none"),
            )
        )
    tv = rows("pid/rpd", "thrust_tv_n_per_s")
    if tv:
        bad = [(v, c, r) for v, c, r in tv if not (r["ratio"] and r["ratio"] >= 1.0)]
        goals.append(
            (
                "RPD thrust total variation ≤ PID's",
                not bad,
                f"{len(tv) - len(bad)}/{len(tv)} pairs; fails: "
                + (", ".join(f"{v}/{c} RPD/PID = {1 / r['ratio']:.2f}" for v, c, r in bad) or "none"),
            )
        )
    adrc = rows("adrc/rpd", "rmse_z_m")
    if adrc:
        bad = [(v, c, r) for v, c, r in adrc if not (r["ratio"] and r["ratio"] >= 1.0)]
        goals.append(
            (
                "RPD mean RMSE ≤ ADRC's in every class (where not: which and why, below)",
                not bad,
                f"{len(adrc) - len(bad)}/{len(adrc)} pairs; ADRC better in: "
                + (", ".join(f"{v}/{c} RPD/ADRC = {1 / r['ratio']:.2f} {_ci_inv(r)}" for v, c, r in bad) or "none"),
            )
        )
    if table1 is not None:
        c = table1["cases"]
        nom, dis = c["nominal"]["rpd"]["rmse_z_m"], c["disturbed"]["rpd"]["rmse_z_m"]
        ratio = c["disturbed"]["pd"]["rmse_z_m"] / dis
        ok = nom <= TABLE1_RPD["nominal"] and dis <= TABLE1_RPD["disturbed"] and ratio >= TABLE1_PD_OVER_RPD
        goals.append(
            (
                "Table I on leonard with the shipped gains: RPD ≤ 0.00095 / 0.0047 m, disturbed PD/RPD ≥ 17",
                ok,
                f"RPD {nom:.5f} / {dis:.5f} m, disturbed PD/RPD {ratio:.1f} (seed {table1['seed']})",
            )
        )
    if study is not None and study.get("runs_from_cache_at_start"):
        goals.append(
            (
                f"the study finishes in ≤ {STUDY_WALL_GOAL_S // 60} minutes",
                False,
                f"not measured by this command: {study['runs_from_cache_at_start']} of its {study.get('runs')} "
                "runs came from the cache of an earlier (interrupted) run",
            )
        )
    elif study is not None and "wall_s" in study:
        n = study.get("runs", 0)
        goals.append(
            (
                f"the study finishes in ≤ {STUDY_WALL_GOAL_S // 60} minutes",
                study["wall_s"] <= STUDY_WALL_GOAL_S,
                f"{study['wall_s'] / 60:.1f} min for {n} runs ({study['wall_s'] / max(n, 1):.2f} s per run "
                f"over {study.get('workers')} workers, transport {study.get('transport')}"
                + (
                    f"; {study['cpu_s']:.0f} CPU-s, {study['cpu_s'] / max(n, 1):.2f} per run"
                    if "cpu_s" in study
                    else ""
                )
                + f"; load average {study.get('loadavg_start')} at the start, "
                f"{study.get('loadavg_end')} at the end)",
            )
        )
    return goals


AIDED_PID_PAIRS = 16
"""Of the 20 (vehicle, class) pairs, the accelerometer-aided RPD's goals against PID and ADRC."""
AIDED_PID_CLASSES = ("waves", "tether_pull")
"""Classes where the aided RPD must reach the PID goal in every pair."""
AIDED_VS_PAPER = 1.10
"""The aided RPD's RMSE at most this times the depth-only RPD's, every class (its bias must not cost)."""


def aided_goals(by_vehicle: Mapping[str, Mapping[str, Any]]) -> list[tuple[str, bool | None, str]]:
    """The goals of the accelerometer-aided RPD (``rpd_accel``; none when it was not flown), against
    the PID, the aided ADRC (the same sensors) and the depth-only RPD, paired by seed."""
    goals: list[tuple[str, bool | None, str]] = []

    def rows(pair: str, metric: str) -> list[tuple[str, str, dict]]:
        return [
            (v, case, r[pair][metric])
            for v, res in by_vehicle.items()
            for case, r in res["ratios"].items()
            if pair in r
        ]

    def listed(items: list[tuple[str, str, dict]], label: str) -> str:
        return ", ".join(f"{v}/{c} {label} = {1 / r['ratio']:.2f} {_ci_inv(r)}" for v, c, r in items) or "none"

    pid = rows("pid/rpd_accel", "rmse_z_m")
    if pid:
        bad = [(v, c, r) for v, c, r in pid if not (r["ratio"] and r["ratio"] >= 1 / GOAL_PID_RATIO)]
        must = [(v, c, r) for v, c, r in bad if c.split("@")[0] in AIDED_PID_CLASSES]
        goals.append(
            (
                f"RPD+accel mean RMSE ≤ {GOAL_PID_RATIO} × PID's in ≥ {AIDED_PID_PAIRS} of 20 pairs and in every "
                + " and ".join(AIDED_PID_CLASSES)
                + " pair",
                len(pid) - len(bad) >= AIDED_PID_PAIRS * len(pid) / 20 and not must,
                f"{len(pid) - len(bad)}/{len(pid)} pairs; fails: " + listed(bad, "RPD+accel/PID"),
            )
        )
    adrc = rows("adrc_accel/rpd_accel", "rmse_z_m")
    if adrc:
        bad = [(v, c, r) for v, c, r in adrc if not (r["ratio"] and r["ratio"] >= 1.0)]
        goals.append(
            (
                f"RPD+accel mean RMSE ≤ ADRC+accel's (the same sensors) in ≥ {AIDED_PID_PAIRS} of 20 pairs",
                len(adrc) - len(bad) >= AIDED_PID_PAIRS * len(adrc) / 20,
                f"{len(adrc) - len(bad)}/{len(adrc)} pairs; ADRC+accel better in: "
                + listed(bad, "RPD+accel/ADRC+accel"),
            )
        )
    tv = rows("pid/rpd_accel", "thrust_tv_n_per_s")
    if tv:
        bad = [(v, c, r) for v, c, r in tv if not (r["ratio"] and r["ratio"] >= 1.0)]
        goals.append(
            (
                "RPD+accel thrust total variation ≤ PID's in every pair",
                not bad,
                f"{len(tv) - len(bad)}/{len(tv)} pairs; fails: " + listed(bad, "RPD+accel/PID"),
            )
        )
    paper = rows("rpd/rpd_accel", "rmse_z_m")
    if paper:
        bad = [(v, c, r) for v, c, r in paper if not (r["ratio"] and 1 / r["ratio"] <= AIDED_VS_PAPER)]
        goals.append(
            (
                f"RPD+accel (with the accelerometer's bias and noise) ≤ {AIDED_VS_PAPER} × the depth-only RPD "
                "in every class",
                not bad,
                f"{len(paper) - len(bad)}/{len(paper)} pairs; fails: " + listed(bad, "RPD+accel/RPD"),
            )
        )
    return goals


def _ci_inv(r: Mapping[str, Any]) -> str:
    ci = r.get("ci95")
    return f"[{1 / ci[1]:.2f}, {1 / ci[0]:.2f}]" if ci else ""


def reading(by_vehicle: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """A short reading of the results, generated from the ratios (no hand-written numbers)."""
    lines = []
    for v, res in by_vehicle.items():
        ratios = res["ratios"]
        for pair, name in (("pd/rpd", "PD"), ("pid/rpd", "PID"), ("adrc/rpd", "ADRC")):
            vals = [(c, r[pair]["rmse_z_m"]) for c, r in ratios.items() if pair in r and r[pair]["rmse_z_m"]["ratio"]]
            if not vals:
                continue
            lo = min(vals, key=lambda x: x[1]["ratio"])
            hi = max(vals, key=lambda x: x[1]["ratio"])
            sig_better = [c for c, r in vals if r["ci95"] and r["ci95"][0] > 1.0]
            sig_worse = [c for c, r in vals if r["ci95"] and r["ci95"][1] < 1.0]
            text = (
                f"- **{v}, RPD vs {name}**: {name}'s mean RMSE is {lo[1]['ratio']:.2f}× ({lo[0]}) to "
                f"{hi[1]['ratio']:.2f}× ({hi[0]}) RPD's; RPD is better with 95 % confidence in "
                f"{len(sig_better)}/{len(vals)} classes"
            )
            if sig_worse:
                text += f", worse in {', '.join(sig_worse)}"
            lines.append(text + ".")
        tv = [(c, r["pid/rpd"]["thrust_tv_n_per_s"]["ratio"]) for c, r in ratios.items() if "pid/rpd" in r]
        if tv:
            lines.append(
                f"- **{v}, thrust variation**: PID/RPD {min(x[1] for x in tv):.2f}–{max(x[1] for x in tv):.2f}"
                " over the classes (> 1: RPD is gentler on the thrusters)."
            )
    return lines


def write_report(root: Path) -> Path:
    """Write ``root/report.md`` (and its box plots); returns its path.

    Raises:
        FileNotFoundError: no results.json under ``root``.
    """
    by_vehicle = find_results(root)
    if not by_vehicle:
        raise FileNotFoundError(f"{root}: no results.json (run groundstation study or experiment first)")
    t1 = root / "table1" / "results.json"
    table1 = json.loads(t1.read_text()) if t1.exists() else None
    sj = root / "study.json"
    study = json.loads(sj.read_text()) if sj.exists() else None
    lines = ["# Robustness study", ""]
    if study is not None:
        lines += [
            f"Command: `{study.get('command', '')}`",
            "",
            f"Machine: {study.get('machine', '')}; wall time {study.get('wall_s', 0) / 60:.1f} min for "
            f"{study.get('runs')} runs ({study.get('workers')} workers, transport {study.get('transport')}"
            + (f", {study['cpu_s']:.0f} CPU-s" if "cpu_s" in study else "")
            + ")"
            + (f"; tuning {study['tune_wall_s'] / 60:.1f} min" if "tune_wall_s" in study else "")
            + (f", {study['tune_cpu_s']:.0f} CPU-s" if "tune_cpu_s" in study else "")
            + ".",
            "",
        ]
    any_res = next(iter(by_vehicle.values()))
    lines += [
        f"Profile: the paper's ({any_res['duration_s']:g} s), control at {any_res['rate_hz']:g} Hz; "
        f"seeds {_seed_text(any_res.get('seeds', [any_res['seed']]))}. Every controller of a class sees the "
        "same noise and disturbance draw for the same seed; intervals are over seeds.",
        "",
    ]
    for v, res in by_vehicle.items():
        lines += [f"## {v}", "", "Gains: " + ", ".join(f"{c}: {_source(s)}" for c, s in res["gains_source"].items())]
        lines += tables(res)
        d = root if (root / "results.json").exists() else root / v
        pngs = box_plots(res, d)
        lines += [""] + [f"![{p.stem}]({p.relative_to(root)})" for p in pngs] + [""]
    lines += ["## Goals", "", "| goal | met | figures |", "|---|---|---|"]
    for goal, ok, detail in check_goals(by_vehicle, table1, study) + aided_goals(by_vehicle):
        lines.append(f"| {goal} | {'yes' if ok else 'no' if ok is not None else '—'} | {detail} |")
    lines += ["", "## Reading", ""] + reading(by_vehicle) + [""]
    path = root / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _seed_text(seeds: Sequence[int]) -> str:
    s = list(seeds)
    return f"{s[0]}–{s[-1]}" if s == list(range(s[0], s[-1] + 1)) and len(s) > 1 else ", ".join(map(str, s))


def _source(s: Any) -> str:
    if s == "shipped":
        return "shipped"
    if isinstance(s, Mapping):
        return (
            f"tuned ({s.get('budget')} runs, cost {s.get('start_cost', math.nan):.3f} → {s.get('cost', math.nan):.3f})"
        )
    return str(s)


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry: write the report, print its path."""
    try:
        path = write_report(Path(args.dir))
    except (OSError, ValueError, KeyError) as err:
        print(f"groundstation study-report: {err}", file=sys.stderr)
        return 2
    print(f"report: {path}")
    return 0
