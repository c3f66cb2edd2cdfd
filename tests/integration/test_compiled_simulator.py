"""The compiled simulator and control tick (the ``[fast]`` extra, numba) against their pure-Python fallback.

One implementation runs both ways (``groundstation.core.jit``): these tests fly
the shipped simulator in this process (compiled when numba is installed) and in
a subprocess where numba cannot be imported, and hold the two to ~1e-9 over
every shipped scenario; the closed loop (the estimate, every law on both model
views, the allocation) the same way; and the paper's Table I (leonard, seed 1,
in process) to the figures the interpreted code gave before the kernels were
compiled.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundstation.analysis.runs import RunSpec, fly_inproc
from groundstation.core import jit
from tests.integration.backend_runs import LOOP_CASES, SCENARIOS, loop_runs, trajectories

ROOT = Path(__file__).resolve().parents[2]
SECONDS = 8.0  # the scenarios' timed disturbances act from 2 s (backend_runs.early)

TABLE_I_M = {  # RMSE of the true depth, m: leonard, seed 1, as the pure-Python simulator flew it
    ("nominal", "pd"): 0.00739887240737544,
    ("nominal", "rpd"): 0.000558349987907799,
    ("nominal", "pid"): 0.003184603678937782,
    ("disturbed", "pd"): 0.05931824432555907,
    ("disturbed", "rpd"): 0.0034333103595794723,
    ("disturbed", "pid"): 0.006076839780475536,
}

HIDE_NUMBA = (
    "import sys, runpy; sys.modules['numba'] = None; sys.argv = ['backend_runs', '{s}'{extra}]; "
    "runpy.run_module('tests.integration.backend_runs', run_name='__main__')"
)


def _pure_python_runs(seconds: float, extra: str = "") -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop(jit.ENV, None)
    done = subprocess.run(
        [sys.executable, "-c", HIDE_NUMBA.format(s=seconds, extra=extra)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=True,
    )
    return json.loads(done.stdout)


@pytest.mark.slow
def test_compiled_and_pure_python_stepping_agree_over_every_shipped_scenario() -> None:
    if not jit.ENABLED:
        pytest.skip("numba is not installed (the [fast] extra): only the pure-Python stepping exists here")
    pure = _pure_python_runs(SECONDS)
    assert pure["backend"] == "python"
    compiled = trajectories(SECONDS)
    assert sorted(pure["runs"]) == sorted(compiled) == SCENARIOS and len(SCENARIOS) >= 10
    for name in SCENARIOS:
        a, b = np.array(compiled[name]), np.array(pure["runs"][name])
        assert a.shape == b.shape == (int(SECONDS / 0.05), 12), name
        assert np.all(np.isfinite(a)), name
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=name)
        assert np.ptp(a[:, 2]) > 0.05, name  # the depth moved: the runs exercise the dynamics


@pytest.mark.slow
def test_the_compiled_tick_flies_the_closed_loop_as_the_pure_python_one() -> None:
    """Every law on both model views, the estimate and the allocation: the same commands tick by tick."""
    if not jit.ENABLED:
        pytest.skip("numba is not installed (the [fast] extra): only the pure-Python tick exists here")
    seconds = 6.0
    pure = _pure_python_runs(seconds, ", 'loop'")
    assert pure["backend"] == "python"
    compiled = loop_runs(seconds)
    assert sorted(pure["loops"]) == sorted(compiled) and len(compiled) == len(LOOP_CASES)
    for name, rows in compiled.items():
        a, b = np.array(rows), np.array(pure["loops"][name])
        assert a.shape == b.shape and a.shape[0] > 0.9 * seconds * 100, name
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=name)
        assert np.ptp(a[:, 0]) > 0.01, name  # the thrusters moved: the runs exercise the laws


def test_numba_switched_off_by_the_environment_runs_as_python() -> None:
    code = (
        "from groundstation.core import jit, model; print(jit.ENABLED, jit.BACKEND, "
        "type(model.diagonal_derivative).__name__)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), jit.ENV: "0"}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120, check=True
    ).stdout.split()
    assert out == ["False", "python", "function"]


@pytest.mark.slow
def test_table_one_is_what_the_pure_python_simulator_gave() -> None:
    for (case, controller), rmse_m in TABLE_I_M.items():
        got = fly_inproc(RunSpec("leonard", case, controller, 1)).metrics["rmse_z_m"]
        assert got == pytest.approx(rmse_m, rel=1e-9), (case, controller)


def test_the_kernel_cache_is_keyed_by_every_kernel_source() -> None:
    """numba checks only the compiled function's own file; the cache folder's digest covers the rest."""
    if not jit.ENABLED:
        pytest.skip("numba is not installed (the [fast] extra): nothing is compiled or cached")
    import sim_vehicle.stepping  # noqa: F401  (registers the kernels)

    names = {Path(p).name for p in jit._SOURCES}
    assert {"model.py", "frames.py", "stepping.py", "thrust_lag.py"} <= names
    folder = jit._cache_dir()
    assert Path(folder).is_dir() and Path(folder).name.startswith("numba-")
