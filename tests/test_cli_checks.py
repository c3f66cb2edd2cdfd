"""Every command-line option given a bad value exits 2 with one line naming the option, no traceback:
table-driven over the subcommands, through the real entry point."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.cli import main
from groundstation.cli.commands import COMMANDS, Command
from groundstation.cli.values import positive_int

BAD = [
    # (argv, the option the line must name)
    (["run", "--rate", "0"], "--rate"),
    (["run", "--rate", "-5"], "--rate"),
    (["run", "--rate", "nan"], "--rate"),
    (["run", "--rate", "abc"], "--rate"),
    (["run", "--rate", "5000"], "--rate"),
    (["run", "--trajectory", "hold:abc"], "--trajectory"),
    (["run", "--trajectory", "missing.csv"], "--trajectory"),
    (["run", "--trajectory", "paper+spin:3"], "--trajectory"),
    (["run", "--gain", "kp_n_m"], "--gain"),
    (["run", "--gain", "nope=1"], "--gain"),
    (["run", "--gain", "kp_n_m=abc"], "--gain"),
    (["run", "--axes", "z,spin"], "--axes"),
    (["run", "--axes", ""], "--axes"),
    (["run", "--controller", "lqr"], "--controller"),
    (["run", "--vehicle", "submarine"], "--vehicle"),
    (["run", "--gains", "missing.toml"], "--gains"),
    (["run", "--duration", "0"], "--duration"),
    (["run", "--duration", "inf"], "--duration"),
    (["run", "--stale-after", "-1"], "--stale-after"),
    (["run", "--grace", "-0.1"], "--grace"),
    (["run", "--log-segment", "0"], "--log-segment"),
    (["run", "--log-segment", "nan"], "--log-segment"),
    (["run", "--turn-rate", "0"], "--turn-rate"),
    (["run", "--spin-us", "-1"], "--spin-us"),
    (["run", "--link", "serial"], "--link"),
    (["run", "--signing-key", "missing.key"], "--signing-key"),
    (["identify", "missing.csv"], "LOG"),  # the positional by its name in the usage line
    (["identify", "--fly", "--rate", "0"], "--rate"),
    (["experiment", "--workers", "0"], "--workers"),
    (["experiment", "--controller", "lqr"], "--controller"),
    (["experiment", "--vehicle", "submarine"], "--vehicle"),
    (["experiment", "--seeds", "x-y"], "--seeds"),
    (["experiment", "--sweep", "current:1"], "--sweep"),
    (["experiment", "--duration", "-1"], "--duration"),
    (["experiment", "--rate", "nan"], "--rate"),
    (["experiment", "--gains", "nowhere"], "--gains"),
    (["study", "--seed", "-1"], "--seed"),
    (["experiment", "--case", "nope"], "--case"),
    (["tune", "--controller", "pd", "--case", "nope"], "--case"),
    (["study", "--tune", "abc"], "--tune"),
    (["study", "--tune", "4", "--tune-case", "nope"], "--tune-case"),
    (["study-report", "nowhere"], "dir"),
    (["tune", "--controller", "pd", "--budget", "0"], "--budget"),
    (["tune", "--controller", "pd", "--weight", "hf"], "--weight"),
    (["tune", "--controller", "pd", "--sigma0", "0"], "--sigma0"),
    (["tradeoff", "--q", "0.5,-1"], "--q"),
    (["report", "missing.csv"], "log"),
    (["bench", "--loop-seconds", "0"], "--loop-seconds"),
    (["sitl-experiment", "--instance", "12"], "--instance"),
    (["sitl-experiment", "--rate", "0"], "--rate"),
    (["calibrate", "--depth", "-1"], "--depth"),
    (["--duration", "-3"], "--duration"),
    (["security-init", "out", "--days", "0"], "--days"),
    (["soak", "--duration", "0"], "--duration"),
    (["soak", "--duration", "60", "--report-every", "nan"], "--report-every"),
    (["soak", "--duration", "60", "--priority", "high"], "--priority"),
    (["fault-relay", "--up", "loss=200%"], "--up"),
    (["fault-relay", "--down", "delay=abc"], "--down"),
    (["fault-relay", "--up", "spin=1"], "--up"),
    (["fault-relay", "--link", "udp", "--loop-port", "0"], "--loop-port"),
    (["tui", "--zenoh-config", "missing.json5"], "--zenoh-config"),
    (["run", "--zenoh-config", "missing.json5"], "--zenoh-config"),
    (["run", "--id", "a/b"], "--id"),
    (["tui", "--id", ""], "--id"),
    (["run", "--connect", "127.0.0.1:7447"], "--connect"),
    (["tui", "--connect", "http/host:1"], "--connect"),
    (["run", "--listen", "tcp/"], "--listen"),
]


@pytest.mark.parametrize("argv,option", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_a_bad_value_exits_2_with_one_line_naming_the_option(
    argv: list[str], option: str, capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # relative "missing" files are missing; nothing is written in the repo
    try:
        code = main(argv)  # the up-front checks return 2
    except SystemExit as exit_:  # argparse's own (a type or a choice) exits 2
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and option in lines[0] and "Traceback" not in err, err


def test_the_console_script_gives_no_traceback_for_the_issues_examples() -> None:
    for argv in (["run", "--rate", "0"], ["run", "--trajectory", "hold:abc"]):
        p = subprocess.run(
            [sys.executable, "-m", "groundstation.cli", *argv], capture_output=True, text=True, timeout=120
        )
        assert p.returncode == 2 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_the_loop_s_options_reach_the_command_typed() -> None:
    """Each value is parsed once, by the CLI: ``run`` gets the loaded preset, the axis set, the depth
    estimate's parameters, the controller's typed overrides and the gains file's controllers."""
    from groundstation.cli.parser import parse
    from groundstation.cli.values import VehiclePreset
    from groundstation.control.estimation.depth_fusion import FusionParams

    argv = ["run", "--axes", "z,yaw", "--fusion", "mode=model", "--fusion", "force_psd=0.5", "--gain", "kp_n_m=80"]
    args, command = parse(argv)
    assert command is not None and command.name == "run"
    assert isinstance(args.vehicle, VehiclePreset) and args.vehicle.name == "leonard"
    assert args.vehicle.params.name == "leonard" and args.axes == ("z", "yaw")
    assert isinstance(args.fusion, FusionParams) and args.fusion.mode == "model"
    assert args.fusion.kalman.force_psd == 0.5
    assert args.gain == {"kp_n_m": 80.0} and args.rate == 100.0
    make, names = args.controller_factory
    assert "rpd" in names and make("rpd", args.gain, args.axes) is not None


def _greet_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--times", type=positive_int, default=1)


def _greet(args: argparse.Namespace) -> int:
    print("hello " * args.times, end="")
    return 0


def test_a_subcommand_is_one_registration(capsys: pytest.CaptureFixture[str]) -> None:
    """A command registered with one ``Command`` entry gets its options, the checks and the one-line errors."""
    greet = Command("greet", "say hello", f"{__name__}:_greet_options", f"{__name__}:_greet")
    assert main(["greet", "--times", "2"], [*COMMANDS, greet]) == 0
    assert capsys.readouterr().out == "hello hello "
    assert main(["greet", "--times", "0"], [*COMMANDS, greet]) == 2
    assert capsys.readouterr().err.strip() == "groundstation greet: error: argument --times: must be > 0, got 0"


def test_an_offline_command_without_its_extra_says_which_to_install_in_one_line(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without scipy, cma and matplotlib, ``study`` names the ``analysis`` extra (the wheel test
    checks the same in a real environment without them)."""
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "cma" else find_spec(name, *a))
    assert main(["study"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "'analysis' extra" in lines[0] and "cma" in lines[0], lines
