"""The subcommands of ``groundstation``, one registration each (docs/design.md §10).

A ``Command`` names the function that adds its options and the one that runs it, as
``"module:function"`` strings imported only when needed (the parser for ``--help`` and the
checks, the runner for the chosen command), the extra it needs, and the step that checks
what depends on several options. Adding a command is one entry here::

    Command("commission", "...", "groundstation.commission.options:add_arguments",
            "groundstation.commission.command:run_from_args"),

With no subcommand: the embedded default (simulated vehicle + control loop + TUI).
"""

from __future__ import annotations

from dataclasses import dataclass

LOOP = "groundstation.cli.loop_options"
STUDY = "groundstation.cli.study_options"
TOOLS = "groundstation.cli.tool_options"


@dataclass(frozen=True)
class Command:
    """One subcommand.

    Attributes:
        name: as typed (``groundstation NAME``).
        help: one line for ``groundstation --help``.
        add_arguments: ``"module:function"``, ``function(parser)`` adds its options.
        run: ``"module:function"``, ``function(args) -> exit code``.
        extra: the pyproject extra it needs (checked before it runs: one line naming it, exit 2).
        resolve: ``"module:function"``, ``function(parser, args)``: checks between options after
            parsing (``parser.error`` on the first bad one), handing typed results on in ``args``.
    """

    name: str
    help: str
    add_arguments: str
    run: str
    extra: str | None = None
    resolve: str | None = None


COMMANDS: tuple[Command, ...] = (
    Command(
        "run", "the control loop alone", f"{LOOP}:add_run_options", f"{LOOP}:run_loop", resolve=f"{LOOP}:resolve_run"
    ),
    Command("tui", "attach the TUI to a running control loop", f"{LOOP}:add_tui_options", f"{LOOP}:run_tui"),
    Command(
        "experiment",
        "reproduce the paper's Table I in SITL; many seeds, cases, sweeps",
        f"{STUDY}:add_experiment_options",
        "groundstation.study.experiment:run_from_args",
        extra="analysis",
    ),
    Command(
        "study",
        "the robustness study: vehicles x classes x controllers x seeds, and its report",
        f"{STUDY}:add_study_options",
        "groundstation.study.robustness:run_from_args",
        extra="analysis",
    ),
    Command(
        "study-report",
        "write DIR/report.md from the results.json files under DIR",
        f"{STUDY}:add_study_report_options",
        "groundstation.study.report:run_from_args",
        extra="analysis",
    ),
    Command(
        "tune",
        "search a controller's gains on a case with CMA-ES -> a gains TOML",
        f"{STUDY}:add_tune_options",
        "groundstation.study.tune:run_from_args",
        extra="analysis",
    ),
    Command(
        "tradeoff",
        "tracking vs thrust activity as the loop's rate estimate is smoothed",
        f"{STUDY}:add_tradeoff_options",
        "groundstation.study.tradeoff:run_from_args",
        extra="analysis",
    ),
    Command(
        "report",
        "RMSE and figures from a recorded run (.csv, .mcap or .tlog)",
        f"{TOOLS}:add_report_options",
        "groundstation.analysis.log_report:run_from_args",
        extra="analysis",
    ),
    Command(
        "convert",
        "rewrite a run log in another format (.csv, .mcap; from .tlog too)",
        f"{TOOLS}:add_convert_options",
        "groundstation.analysis.log_report:convert_from_args",
    ),
    Command(
        "live-view",
        "serve the loop's live status to Foxglove (WebSocket, read-only)",
        f"{TOOLS}:add_live_view_options",
        "groundstation.foxglove.live_view:run_from_args",
    ),
    Command(
        "bench",
        "performance figures -> DIR/bench.json",
        f"{TOOLS}:add_bench_options",
        "groundstation.bench.suite:run_from_args",
    ),
    Command(
        "identify",
        "fly an excitation and/or fit the heave model from a run; write a preset",
        f"{LOOP}:add_identify_options",
        f"{LOOP}:run_identify",
        extra="analysis",
        resolve=f"{LOOP}:resolve_run",
    ),
    Command(
        "sitl-experiment",
        "PD, RPD, PID and ArduSub's ALT_HOLD on the ArduSub SITL firmware",
        "groundstation.firmware.sitl_experiment:add_arguments",
        "groundstation.firmware.sitl_experiment:run_from_args",
    ),
    Command(
        "calibrate",
        "fit heave force against MANUAL_CONTROL on an ArduSub vehicle",
        "groundstation.identify.calibrate:add_arguments",
        "groundstation.identify.calibrate:run_from_args",
    ),
    Command(
        "commission",
        "check, measure, identify, tune on a twin and verify an ArduSub vehicle -> DIR/<name>.toml",
        "groundstation.commission.options:add_arguments",
        "groundstation.commission.command:run_from_args",
        extra="analysis",
    ),
    Command(
        "security-init",
        "a CA, certificates, passwords and zenoh configs (mTLS + ACL)",
        f"{TOOLS}:add_security_options",
        "groundstation.launch.security:run_from_args",
    ),
    Command(
        "fault-relay",
        "delay, jitter, loss, duplication, reordering, corruption between vehicle and loop (zenoh or MAVLink UDP)",
        "groundstation.launch.fault_relay_command:add_arguments",
        "groundstation.launch.fault_relay_command:run_from_args",
    ),
    Command(
        "soak",
        "hours of simulator + loop + client: missed ticks, lateness, FAILSAFE, reconnects, memory, log rows per period",
        "groundstation.launch.soak:add_arguments",
        "groundstation.launch.soak:run_from_args",
    ),
)
