"""The controller registry: one declaration per controller, read by the docs, the gains files and the loop.

The gains reference page (docs/reference/gains.md) must be the registry's table, and the worked
example of docs/development/adding-a-controller.md runs exactly as printed: its module and its
registry entry, flown on the shipped simulator in process.
"""

from __future__ import annotations

import math
import re
import sys
import types
from pathlib import Path

import pytest

from groundstation.config.gains import controller_factory, load_gains, parse_gain_overrides
from groundstation.config.load import ConfigError, load_vehicle
from groundstation.control import registry
from groundstation.control.laws.default_gains import pd_defaults
from groundstation.control.registry import REGISTRY, ControllerSpec
from groundstation.core.model import heave_params
from groundstation.runtime.loop import ControlLoop, LoopConfig
from sim_vehicle.inproc import InProcessLink
from sim_vehicle.scenario import load_scenario
from tests.integration.loop_helpers import Records, truth_rmse_m

DOCS = Path(__file__).resolve().parents[2] / "docs"
GAINS_PAGE = (DOCS / "reference" / "gains.md").read_text(encoding="utf-8")
EXAMPLE_PAGE = (DOCS / "development" / "adding-a-controller.md").read_text(encoding="utf-8")
LEONARD = load_vehicle("leonard")


def test_the_docs_gains_table_is_the_registry_s() -> None:
    found = re.search(r"<!-- gains-table:[^>]*-->\n(.*?)\n<!-- /gains-table -->", GAINS_PAGE, re.S)
    assert found, "docs/reference/gains.md lacks the gains-table markers"
    assert found.group(1) == registry.gains_table(LEONARD), (
        "docs/reference/gains.md is stale: python docs/scripts/generate.py"
    )


@pytest.mark.parametrize("name", registry.names())
def test_every_entry_s_defaults_fill_its_schema_and_build_its_controller(name: str) -> None:
    spec = registry.spec(name)
    defaults = spec.defaults(LEONARD).as_dict()
    assert list(defaults) == [g.name for g in spec.gains]
    for g in spec.gains:
        assert g.unit and g.doc, f"{name}.{g.name} lacks a unit or a meaning"
        g.check(defaults[g.name])
    for axes in spec.axes:  # a controller reports the gains of its active axes and the shared ones
        controller = spec.make(LEONARD, None, axes)
        active = {g.name for g in spec.gains if not g.axis or g.axis in axes}
        assert controller.name == name and controller.axes == axes
        assert controller.gains() == {k: v for k, v in defaults.items() if k in active}


def test_the_shipped_gains_files_have_a_table_per_controller_and_nothing_unknown() -> None:
    for vehicle in ("leonard", "bluerov2", "bluerov2_heavy"):
        make, names = controller_factory(load_vehicle(vehicle), vehicle, None)
        assert names == registry.names()
        for name in names:
            assert make(name, None).name == name


def test_a_gains_file_error_names_file_table_key_and_reason(tmp_path: Path) -> None:
    bad = tmp_path / "g.toml"
    bad.write_text("[pid]\nmax_force_n = 10\n")
    with pytest.raises(ConfigError, match="pid.max_force_n: unknown gain") as exc:
        load_gains(LEONARD, bad)
    assert exc.value.path == str(bad)
    bad.write_text("[lqr]\nq = 1\n")
    with pytest.raises(ConfigError, match="unknown controller table"):
        load_gains(LEONARD, bad)


def test_gain_overrides_are_typed_by_the_schema() -> None:
    assert parse_gain_overrides(["kp_n_m=80", "scheme=implicit", "bumpless=false"], "rpd") == {
        "kp_n_m": 80.0,
        "scheme": "implicit",
        "bumpless": False,
    }
    for item, word in (
        ("kp", "KEY=VALUE"),
        ("kp=1", "unknown gain"),
        ("kp_n_m=-1", "> 0"),
        ("scheme=euler", "explicit|implicit"),
    ):
        with pytest.raises(ConfigError, match=word):
            parse_gain_overrides([item], "rpd")
    with pytest.raises(ConfigError, match="unknown controller"):
        parse_gain_overrides([], "lqr")


# --------------------------------------------------------------------------- the docs' worked example


def _docs_example() -> tuple[types.ModuleType, str]:
    blocks = re.findall(r"```python\n(.*?)```", EXAMPLE_PAGE, re.S)
    module = types.ModuleType("pdi")
    sys.modules["pdi"] = module
    exec(compile(blocks[0], "adding-a-controller.md (pdi.py)", "exec"), module.__dict__)
    return module, blocks[1]


def test_the_docs_worked_example_adds_a_controller_that_flies() -> None:
    pdi, entry = _docs_example()
    names = {**vars(pdi), "ControllerSpec": ControllerSpec, "pd_defaults": pd_defaults, "heave_params": heave_params}
    spec = eval(entry.strip().rstrip(","), names)  # noqa: S307 - the docs' own text
    specs = {**REGISTRY, spec.name: spec}

    def fly(name: str) -> tuple[float, ControlLoop]:
        link = InProcessLink(LEONARD, load_scenario("nominal"), seed=1)
        records = Records()
        cfg = LoopConfig(lockstep=True, controller=name, controllers=tuple(specs), trajectory="paper")
        loop = ControlLoop(
            link,
            LEONARD,
            lambda n, g, axes: specs[n].make(LEONARD, g, axes),
            cfg,
            recorder=records,
            truth_depth=link.truth_depth,
            clock=link.clock,
        )
        assert loop.arm_when_ready(10.0)[0]
        loop.run(70.0)
        assert loop.safety.state.value == "ARMED"
        return truth_rmse_m(records.armed()), loop

    pdi_rmse, loop = fly("pdi")
    pd_rmse, _ = fly("pd")
    assert pdi_rmse < 3e-3 and pdi_rmse < 0.5 * pd_rmse  # the integral removes PD's offset
    assert spec.resolve({"ki_n_m_s": 5.0}, spec.defaults(LEONARD).as_dict(), "x").as_dict()["ki_n_m_s"] == 5.0
    ok, reason = loop.handle("set_gains", {"gains": {"ki_n_m_s": 10.0}}, loop.clock())
    assert ok, reason
    assert loop.status()["gains"]["ki_n_m_s"] == 10.0 and not math.isnan(loop.last.heave.disturbance_term)
    assert "| pdi |" not in registry.gains_table(LEONARD)  # only the shipped entries are in the table
