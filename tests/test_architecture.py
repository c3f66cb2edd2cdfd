"""Import hygiene: the pure math never loads I/O libraries (checked in a fresh interpreter).

Static checks cannot see deferred imports, so each module is imported in a
subprocess and ``sys.modules`` is inspected (harlequin's test_import_hygiene idea).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

FORBIDDEN = ("zenoh", "pymavlink", "textual", "matplotlib")

PURE_MODULES = [
    "groundstation.core.types", "groundstation.core.frames", "groundstation.core.params",
    "groundstation.core.model", "groundstation.core.thruster", "groundstation.core.pd",
    "groundstation.core.sm_eso", "groundstation.core.rpd", "groundstation.core.reference",
    "groundstation.core.differentiator", "groundstation.core.allocation",
    "groundstation.core.controllers", "groundstation.safety", "groundstation.metrics",
    "config.load", "drivers.wire", "drivers.mavlink_codec", "drivers.ardusub_mixing",
    "drivers.mavlink_output", "drivers.mavlink_telemetry", "drivers.mavlink_signing", "drivers.mavlink_tlog",
    "groundstation.core.pid", "groundstation.controller_config",
    "groundstation.core.depth_fusion", "drivers.mavlink_streams", "drivers.ardusub_preset",
]


def _loaded_after_import(module: str) -> set[str]:
    code = f"import sys, {module}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return {m.split(".")[0] for m in out.stdout.split()}


@pytest.mark.parametrize("module", PURE_MODULES)
def test_pure_module_loads_no_io_library(module: str) -> None:
    loaded = _loaded_after_import(module)
    assert not loaded & set(FORBIDDEN), f"{module} pulls in {sorted(loaded & set(FORBIDDEN))}"


def test_control_loop_does_not_load_the_tui() -> None:
    loaded = _loaded_after_import("groundstation.loop")
    assert "textual" not in loaded and "matplotlib" not in loaded
