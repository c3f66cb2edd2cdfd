"""The documentation stays true: its generated pages are current, the commands it tells a user to copy
run, and it names only what exists.

- The README is a front page (at most 250 lines).
- The generated pages (command line, gains, log columns, benchmarks) are what
  ``docs/scripts/generate.py`` writes from the code.
- Every file path and module the README and the docs name exists; the architecture page's layers are
  those ``tests/test_architecture.py`` enforces.
- No doc, docstring, comment or config comment carries words about how the project was developed
  (numbered development rounds, issue numbers, "migration notes", times of runs, branch names, output
  folders of runs), and nothing refers to a path outside the repository.
- The commands a user copies are run: the quick start's headless smoke run, the Table I command (its
  figures checked against the README and the Table I page), the simulator identification command,
  and the first dive against ArduSub's SITL firmware (skipped, with the reason, where it is absent).
"""

from __future__ import annotations

import ast
import asyncio
import importlib.util
import io
import json
import math
import re
import shlex
import socket
import subprocess
import sys
import tokenize
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

from drivers.ardusub.sitl import SitlProcess, find_run_sitl, free_instance
from drivers.host.ports import free_endpoint, free_port
from groundstation.launch.sim_process import SimProcess
from groundstation.logs.readers import read_run

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
PACKAGES = ("groundstation", "drivers", "sim_vehicle", "tests", "examples", "docs/scripts")


def _generator() -> ModuleType:
    spec = importlib.util.spec_from_file_location("docs_generate", DOCS / "scripts" / "generate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _doc_pages() -> list[Path]:
    return [README, ROOT / "CHANGELOG.md", *sorted(DOCS.rglob("*.md"))]


def _page(path: str) -> str:
    return (DOCS / path).read_text(encoding="utf-8")


def _code_blocks(text: str) -> list[str]:
    return re.findall(r"```(?:sh|text)?\n(.*?)```", text, re.S)


def _command(text: str, starts: str) -> list[str]:
    """The first command in the page's code blocks that starts with ``starts`` (continuations joined)."""
    for block in _code_blocks(text):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            line = line.split("  #")[0].strip().removesuffix("&").strip()
            if line.startswith(starts):
                return shlex.split(line)
    raise AssertionError(f"no command starting {starts!r} in the page")


# --------------------------------------------------------------------------- the front page, generated pages


def test_the_readme_is_a_front_page() -> None:
    lines = README.read_text(encoding="utf-8").count("\n")
    assert lines <= 250, f"README.md has {lines} lines: it is a front page, the rest goes into docs/"


def test_the_generated_pages_are_what_the_code_says() -> None:
    stale = _generator().stale()
    assert not stale, f"stale generated pages {stale}: python docs/scripts/generate.py"


def test_every_log_column_has_a_meaning_on_its_page() -> None:
    from groundstation.logs.csv_recorder import COLUMNS

    meaning = _generator().column_meaning
    for name, _ in COLUMNS:
        assert meaning(name), name  # KeyError names a column the page does not describe


def test_the_table_i_figures_of_the_readme_and_the_page_agree() -> None:
    tables = [
        re.search(r"<!-- table-1:.*?-->\n(.*?)<!-- /table-1 -->", t, re.S)
        for t in (README.read_text(), _page("research/table-1.md"))
    ]
    assert all(tables), "the Table I markers are missing"
    assert tables[0].group(1) == tables[1].group(1)  # type: ignore[union-attr]


# --------------------------------------------------------------------------- what the docs name exists

PATH = re.compile(r"(?<![\w/.-])((?:groundstation|drivers|sim_vehicle|tests|config|examples|docs)/[\w./-]*\w)")
SHORT_PATH = re.compile(
    r"(?<![\w/.-])((?:core|control|runtime|logs|client|tui|launch|analysis|study|bench|identify|firmware|cli|foxglove)/[\w/]*\w\.py)"
)
MODULE = re.compile(r"(?<![\w.])((?:groundstation|drivers|sim_vehicle)(?:\.\w+)+)")
PROPOSED = {"groundstation/control/laws/pdi.py", "groundstation/config/data"}  # the example's module; the wheel's
GENERATED_OUT = {"docs/assets/tui.svg"}


def _module_source(dotted: str) -> tuple[str, list[str]] | None:
    """The longest prefix of ``dotted`` that is a module of ours (its source), and the names after it."""
    parts = dotted.split(".")
    for n in range(len(parts), 0, -1):
        base = ROOT.joinpath(*parts[:n])
        for file in (base.with_suffix(".py"), base / "__init__.py"):
            if file.is_file():
                return file.read_text(encoding="utf-8"), parts[n:]
    return None


def _defines(source: str, name: str) -> bool:
    """The module's source defines or imports ``name`` (a def, a class, an assignment, an attribute)."""
    n = re.escape(name)
    return bool(re.search(rf"(?m)^\s*(?:async def|def|class)\s+{n}\b|^\s*{n}\s*[:=]|\bimport\b.*\b{n}\b", source))


def test_every_path_and_module_the_docs_name_exists() -> None:
    missing: list[str] = []
    for page in _doc_pages():
        if page.name == "CHANGELOG.md":
            continue  # history names what was
        text = page.read_text(encoding="utf-8")
        where = page.relative_to(ROOT)
        for path in set(PATH.findall(text)) - PROPOSED:
            if not (ROOT / path).exists() and "<" not in path and "*" not in path:
                missing.append(f"{where}: {path}")
        for path in set(SHORT_PATH.findall(text)):
            if not (ROOT / "groundstation" / path).exists() and not (ROOT / path).exists():
                missing.append(f"{where}: {path}")
        for dotted in set(MODULE.findall(text)):
            found = _module_source(dotted)
            if found is None:
                missing.append(f"{where}: {dotted}")
                continue
            source, rest = found
            if rest and not _defines(source, rest[0]):
                missing.append(f"{where}: {dotted} ({rest[0]} is not in its module)")
    assert not missing, "the docs name what does not exist:\n" + "\n".join(sorted(missing))


def test_the_architecture_page_has_the_layers_the_test_enforces() -> None:
    from tests.test_architecture import ALLOWED

    table = re.search(r"<!-- layers:.*?-->\n(.*?)<!-- /layers -->", _page("development/architecture.md"), re.S)
    assert table, "the layers markers are missing"
    layers = re.findall(r"^\| `([\w.]+)` \|", table.group(1), re.M)
    assert sorted(layers) == sorted(ALLOWED), "docs/development/architecture.md lists other layers"
    short = {k: k.removeprefix("groundstation.") for k in ALLOWED}
    for row in re.findall(r"^\| `([\w.]+)` \| [^|]+ \| ([^|]+) \|$", table.group(1), re.M):
        layer, listed = row
        if "loop's layers" in listed or listed.strip() in ("anything", "nothing of the project"):
            continue
        names = {n.strip() for n in listed.split(",")}
        assert names == {short[k] for k in ALLOWED[layer]}, f"{layer}: the page says {names}"


# --------------------------------------------------------------------------- no development log, nothing outside

DEV_LOG = [
    (re.compile(r"\bissues?\s*#?\d+", re.I), "an issue number"),
    (re.compile(r"(?<![\w&#/])#\d{1,4}\b(?![\w-])"), "an issue number"),
    (re.compile(r"\bmigration notes?\b", re.I), "migration notes"),
    (re.compile(r"\bsessions?\s*\d+\b", re.I), "a numbered development session"),
    (re.compile(r"\b(?:this|last|previous|earlier|later|that) session\b", re.I), "a development session"),
    (re.compile(r"\b(?:first|second|third|fourth|fifth) pass\b", re.I), "a numbered development round"),
    (re.compile(r"\bitem \d+\b", re.I), "an item of an issue"),
    (re.compile(r"\b\d{1,2}:\d{2}(?::\d{2})?\s*UTC\b"), "the time of a run"),
    (re.compile(r"\b202\d-\d\d-\d\d\b"), "the date of a run"),
    (re.compile(r"\((?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7}\)"), "a commit of the project's history"),
    (re.compile(r"\bthe issue(?:'s)?\b", re.I), "the issue it was developed for"),
    (re.compile(r"\b(?:on |the )?branch(?:es)? `[\w./-]+`", re.I), "a branch name"),
    (re.compile(r"\bdraft section\b", re.I), "a draft"),
    (re.compile(r"\bhelpers?'? (?:test )?suites?\b|\bother helpers\b", re.I), "the development machine's other work"),
]


def _out_folders() -> set[str]:
    """The output folders a user is told about: the commands' defaults and the Makefile's."""
    from groundstation.cli.parser import build_parser

    found = set(re.findall(r"\bout/[\w-]+", (ROOT / "Makefile").read_text()))
    stack = [build_parser()]
    while stack:
        parser = stack.pop()
        for action in parser._actions:
            if isinstance(action.default, str) and action.default.startswith("out/"):
                found.add(action.default)
            for sub in (getattr(action, "choices", None) or {}).values() if hasattr(action, "_name_parser_map") else ():
                stack.append(sub)
    return found


def _comments_and_docstrings(path: Path) -> Iterator[tuple[int, str]]:
    """(line, text) of every comment and docstring of a Python file."""
    source = path.read_text(encoding="utf-8")
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            yield tok.start[0], tok.string
    for node in ast.walk(ast.parse(source)):  # docstrings, of modules, classes, functions and attributes
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            yield node.lineno, node.value.value


def _texts() -> Iterator[tuple[str, str]]:
    """(where, text) of everything a user reads: the docs whole, the code's comments and docstrings."""
    for page in _doc_pages():
        yield str(page.relative_to(ROOT)), page.read_text(encoding="utf-8")
    for name in ("mkdocs.yml", "CITATION.cff", "pyproject.toml", "Makefile", ".ci/run"):
        yield name, (ROOT / name).read_text(encoding="utf-8")
    for toml in sorted((ROOT / "config").rglob("*.toml")):
        comments = "\n".join(line.partition("#")[2] for line in toml.read_text(encoding="utf-8").splitlines())
        yield str(toml.relative_to(ROOT)), comments
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if path == Path(__file__):
                continue  # this file names the patterns it looks for
            for line, text in _comments_and_docstrings(path):
                yield f"{path.relative_to(ROOT)}:{line}", text


def test_no_words_about_how_the_project_was_developed() -> None:
    allowed_out = _out_folders()
    found = []
    for where, text in _texts():
        seen: set[int] = set()
        for pattern, what in DEV_LOG:
            for m in pattern.finditer(text):
                if not seen & set(range(m.start(), m.end())):
                    found.append(f"{where}: {what}: {m.group(0)!r}")
                seen.update(range(m.start(), m.end()))
        found += [
            f"{where}: the output folder of a run: {m!r}"
            for m in re.findall(r"(?<![\w/])out/[\w.-]+", text)
            if m.rstrip(".") not in allowed_out
        ]
    assert not found, "development-log words in the repository:\n" + "\n".join(found)


def test_nothing_refers_to_a_path_outside_the_repository() -> None:
    outside = re.compile(r"\.\./shared|/work/|\.\./\.\./")
    found = [f"{where}: {m.group(0)}" for where, text in _texts() for m in outside.finditer(text)]
    assert not found, "paths outside the repository:\n" + "\n".join(found)


# --------------------------------------------------------------------------- the commands a user copies


def _groundstation(argv: list[str], cwd: Path, timeout_s: float = 600.0) -> subprocess.CompletedProcess[str]:
    assert argv[0] == "groundstation", argv
    return subprocess.run(
        [sys.executable, "-m", "groundstation.cli", *argv[1:]],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


@pytest.mark.slow
def test_the_quick_start_smoke_run_works_as_written(tmp_path: Path) -> None:
    command = ".venv/bin/groundstation --headless --duration 20"
    for text in (README.read_text(), _page("getting-started/simulator.md")):
        assert command in text
    done = _groundstation(["groundstation", *shlex.split(command)[1:]], tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "embedded session up" in done.stdout, done.stdout
    status = [line for line in done.stdout.splitlines() if line.startswith("t=")]
    assert any("ARMED" in line for line in status), done.stdout
    assert list((tmp_path / "runs").glob("*.csv")), "the run's log is missing"


def _table(text: str) -> dict[tuple[str, str], str]:
    block = re.search(r"<!-- table-1:.*?-->\n(.*?)<!-- /table-1 -->", text, re.S)
    assert block
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in block.group(1).strip().splitlines()]
    header = [h.split(" ")[0].lower() for h in rows[0]]
    return {
        (row[0], header[i]): row[i] for row in rows[2:] for i in range(1, len(row)) if header[i] in ("pd", "rpd", "pid")
    }


@pytest.mark.slow
def test_the_table_i_command_prints_the_documented_table(tmp_path: Path) -> None:
    page = _page("research/table-1.md")
    argv = _command(page, "groundstation experiment")
    assert argv == _command(README.read_text(), "groundstation experiment"), "the README and the page differ"
    out = tmp_path / "experiment"
    argv[argv.index("--out") + 1] = str(out)
    done = _groundstation(argv, ROOT)  # from the clone, as the page says; the output goes to tmp_path
    assert done.returncode == 0, done.stdout + done.stderr
    results = json.loads((out / "results.json").read_text())
    for (case, controller), documented in _table(page).items():
        flown = results["cases"][case][controller]["rmse_z_m"]
        decimals = len(documented.split(".")[1])  # the table shows the figures rounded to its decimals
        assert f"{flown:.{decimals}f}" == documented, (case, controller, flown, documented)


@pytest.mark.slow
def test_the_simulator_identification_command_works_as_written(tmp_path: Path) -> None:
    page = _page("ardusub/identification.md")
    sim_argv = _command(page, "sim-vehicle")
    assert sim_argv[1:] == ["--vehicle", "leonard", "--scenario", "nominal", "--lockstep", "--seed", "1"], sim_argv
    argv = _command(page, "groundstation identify --fly --vehicle leonard")
    argv[argv.index("--log") + 1] = str(tmp_path / "identify-sim.csv")
    with SimProcess("leonard", "nominal", "idoc", seed=1, lockstep=True) as sim:
        argv += ["--id", "idoc", "--connect", sim.endpoint, "--listen", free_endpoint()]  # free ports, not 7447
        done = _groundstation(argv, ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "identify-sim.identified.toml").is_file(), done.stdout
    assert "preset overlay:" in done.stdout


RUN_SITL = find_run_sitl()


@pytest.mark.slow
@pytest.mark.skipif(
    RUN_SITL is None, reason="ArduSub SITL firmware not installed (RPD_ARDUSUB_RUN_SITL names run-sitl)"
)
def test_the_first_dive_rehearsal_flies_the_firmware_as_written(tmp_path: Path) -> None:
    page = _page("ardusub/first-dive.md")
    parm = re.search(r"printf '(.*?)' > gcs\.parm", page)
    assert parm, "the page's gcs.parm line is missing"
    params = dict(line.split() for line in parm.group(1).split("\\n") if line)
    argv = _command(page, "groundstation run --vehicle ardusub_sitl")
    port = free_port(socket.SOCK_DGRAM)
    link = argv.index("--link") + 1
    assert argv[link] == "mavlink:udpin:127.0.0.1:14550"
    argv[link] = f"mavlink:udpin:127.0.0.1:{port}"
    argv += ["--log", str(tmp_path / "dive"), "--listen", free_endpoint()]
    sitl = SitlProcess(port, free_instance(), {k: float(v) for k, v in params.items()}, tmp_path / "sitl.log")
    try:
        sitl.start()
        done = _groundstation(argv, ROOT, timeout_s=300.0)
    finally:
        sitl.stop()
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    cols = read_run(tmp_path / "dive.csv")
    armed = [i for i, s in enumerate(cols["state"]) if s == "ARMED"]
    assert armed, "the loop never armed"
    t = cols["t_s"]
    last = [i for i in armed if t[i] > t[armed[-1]] - 10.0]
    depth = [cols["depth_est_m"][i] for i in last]
    assert all(abs(d - 1.0) < 0.1 for d in depth), f"depth over the last 10 s armed: {min(depth)}..{max(depth)}"
    yaw = [cols["err_yaw"][i] for i in last]
    assert all(abs(e) < math.radians(5.0) for e in yaw), "the heading was not held"


@pytest.mark.slow
def test_the_screenshot_script_exports_the_real_tui_flying(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("docs_screenshot", DOCS / "scripts" / "screenshot.py")
    assert spec is not None and spec.loader is not None
    shot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shot)
    svg = asyncio.run(shot.capture(tmp_path / "tui.svg", seconds=3.0)).read_text(encoding="utf-8")
    assert svg.startswith("<svg") and "ARMED" in svg and "RPD" in svg
    assert "tui.svg" in README.read_text() and (DOCS / "assets" / "tui.svg").read_text().startswith("<svg")
