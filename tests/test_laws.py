"""The control-law interface: every registered law keeps the contract of
``hybridauv.control.laws``, and a fourth law from outside the package runs everywhere.

The contract test is the laws' ``check_env`` (as tests/test_forms.py is the forms'): a law
module that passes it can be driven by the stack, the gain procedure, tuning and the
studies. The plug-in test defines a saturated P law in ``tests/data/plugin_law`` (no file
of the package changes), registers it through the ``hybridauv.laws`` entry point of a
distribution that exists only in a temporary folder, and runs ``design``, ``run``,
``compare`` and ``montecarlo`` on it, each as the real command in its own process.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import typing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybridauv.control import laws
from hybridauv.control.config import ControllerBase, DofBase
from hybridauv.core.state import CONTROLLED_DOFS, CONTROLLED_INDEX, DOF_LABELS, N_DOF
from hybridauv.stack.stack import ControlStack
from hybridauv.studies.design import design
from hybridauv.vehicle.forms import load_vehicle

PLUGIN = Path(__file__).parent / "data" / "plugin_law"
UNCONTROLLED = [i for i in range(N_DOF) if i not in CONTROLLED_INDEX]
#: m: bound on the saturated P law's depth error on fig. 7 (a 2 m sine) after 30 s. Measured
#: 0.58 m: a P law lags a moving reference, and has no integral to learn a static force.
DEPTH_BOUND = 0.8


@pytest.fixture(scope="module")
def oid1():
    return load_vehicle("oid1")


@pytest.fixture(scope="module")
def designed(oid1):
    return design(oid1)


def test_the_builtin_laws_are_registered_once():
    kinds = laws.law_kinds()
    assert kinds[:3] == ("splane", "msc", "pid") and len(set(kinds)) == len(kinds)
    for m in laws.LAW_MODULES:
        assert laws.law_module(m.KIND) is m
    # A module with the whole contract but a taken kind is refused.
    fake = type(laws.msc)("fake")
    for name in laws.CONTRACT:
        setattr(fake, name, getattr(laws.pid, name))
    fake.KIND = "msc"
    with pytest.raises(ValueError, match="already registered"):
        laws.register_law(fake)


def test_a_module_without_the_contract_is_refused():
    module = type(laws.msc)("half_a_law")
    module.KIND = "half"
    with pytest.raises(TypeError, match="lacks"):
        laws.register_law(module)
    assert "half" not in laws.law_kinds()


@pytest.mark.parametrize("law", laws.LAW_MODULES, ids=lambda m: m.KIND)
def test_every_law_keeps_the_contract(law, oid1, designed):
    assert typing.get_args(law.Config.model_fields["kind"].annotation) == (law.KIND,)
    assert issubclass(law.Config, ControllerBase)
    for dof in CONTROLLED_DOFS:
        assert issubclass(law.Config.model_fields[dof].annotation, DofBase), dof
    assert isinstance(law.SUMMARY, str) and law.SUMMARY
    assert all(isinstance(p, str) and isinstance(u, str) for p, u in law.INTERNALS) and law.INTERNALS
    for name in law.TUNED:
        section, _, key = name.partition(".")
        assert section in CONTROLLED_DOFS and key in law.GAIN_KEYS
        assert key in law.Config.model_fields[section].annotation.model_fields
    # The gain procedure designs it, the file validates, and its gains are (6,) arrays with
    # zeros where a DOF is not controlled.
    cfg = designed[law.KIND]
    assert isinstance(cfg, law.Config)
    laws.check_against_vehicle(cfg, oid1)
    g = law.gains(cfg)
    assert isinstance(g, law.Gains)
    for value in g:
        if isinstance(value, np.ndarray):
            assert value.shape == (N_DOF,) and value.dtype == np.float64
    # The stack names its internals after the law.
    stack = ControlStack(oid1, cfg)
    for prefix, unit in law.INTERNALS:
        for d in DOF_LABELS:
            i = stack.info_names.index(f"{prefix}_{d}")
            assert stack.info_units[i] == unit


def _step(law, g, e_n, ed_n, u_n, mem):
    out = [np.zeros(N_DOF) for _ in range(3)]
    internals = np.zeros(len(law.INTERNALS) * N_DOF)
    law.step(g, e_n, ed_n, u_n, 0.5, np.full(N_DOF, 300.0), mem, *out, internals)
    return (*out, internals)


errors6 = st.lists(st.floats(-50.0, 50.0), min_size=N_DOF, max_size=N_DOF).map(np.array)


@pytest.mark.parametrize("law", laws.LAW_MODULES, ids=lambda m: m.KIND)
@settings(max_examples=60, deadline=None)
@given(e_n=errors6, ed_n=errors6, u_n=st.floats(-2.0, 2.0), mem=errors6)
def test_every_law_step_is_finite_pure_and_touches_only_controlled_dofs(law, designed, e_n, ed_n, u_n, mem):
    g = law.gains(designed[law.KIND])
    mem_in = mem.copy()
    first = _step(law, g, e_n, ed_n, u_n, mem)
    again = _step(law, g, e_n, ed_n, u_n, mem)
    np.testing.assert_array_equal(mem, mem_in)  # the memories before the step are not modified
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)  # deterministic
        assert np.all(np.isfinite(a))
    fb, static, mem_out, _ = first
    for i in UNCONTROLLED:
        assert fb[i] == 0.0 and static[i] == 0.0 and mem_out[i] == 0.0


@pytest.mark.parametrize("law", laws.LAW_MODULES, ids=lambda m: m.KIND)
def test_every_law_is_silent_at_zero_error_after_its_trim_rule(law, designed):
    """From its trim memories, at zero error, a law's feedback part is zero and its memories
    do not move: the bumpless start (the output is the static part alone)."""
    g = law.gains(designed[law.KIND])
    trim = np.array([12.0, 0.0, -7.5, 0.0, 3.0, -1.0])
    mem = np.zeros(N_DOF)
    law.trim_memory(g, trim, mem)
    zeros = np.zeros(N_DOF)
    out = [np.zeros(N_DOF) for _ in range(3)]
    law.step(g, zeros, zeros, 0.5, 1e-300, np.full(N_DOF, 300.0), mem, *out, np.zeros(len(law.INTERNALS) * N_DOF))
    fb, static, mem_out = out
    np.testing.assert_array_equal(fb, 0.0)
    np.testing.assert_allclose(mem_out, mem, atol=1e-12)
    assert static[0] == pytest.approx(12.0)  # every law's surge starts at the trim force


# --------------------------------------------------------------------------- the fourth law
def _plugin_env(tmp_path: Path) -> dict:
    """A folder holding the law module and a distribution whose only content is its entry point."""
    site = tmp_path / "site"
    dist = site / "satp_law-0.1.dist-info"
    dist.mkdir(parents=True)
    (site / "satp_law.py").write_text((PLUGIN / "satp_law.py").read_text())
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: satp-law\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[{laws.ENTRY_POINT_GROUP}]\nsatp = satp_law\n")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    # The plug-in's kernels and the stack compiled for its gains stay out of the suite's cache:
    # the commands get a copy of it (the built-in kernels load instead of compiling again,
    # about 2 of this test's 3.5 min), and write only to the copy.
    cache = tmp_path / "numba_cache"
    suite_cache = os.environ.get("NUMBA_CACHE_DIR")
    if suite_cache and Path(suite_cache).is_dir():
        shutil.copytree(suite_cache, cache)
    env["NUMBA_CACHE_DIR"] = str(cache)
    env["MPLBACKEND"] = "Agg"
    return env


def _hybridauv(env, cwd, *args, timeout=600):
    proc = subprocess.run([sys.executable, "-m", "hybridauv.cli.main", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"hybridauv {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr
    return proc


def test_a_fourth_law_from_outside_the_package_runs_in_every_command(tmp_path):
    env = _plugin_env(tmp_path)
    designed = tmp_path / "designed"
    _hybridauv(env, tmp_path, "design", "oid1", "--out", str(designed), "--accept-failures")
    satp = designed / "satp_oid1.toml"
    assert satp.exists() and (designed / "msc_oid1.toml").exists()

    _hybridauv(env, tmp_path, "run", "fig7_depth_sine", "--controller", str(satp), "--duration", "120",
               "--out", str(tmp_path / "run"))
    metrics = (tmp_path / "run" / "metrics.csv").read_text()
    assert "satp" in metrics
    # It really controls: the depth follows fig. 7's sine (an error bound, not a copy of a run).
    import pandas as pd

    log = pd.read_csv(next((tmp_path / "run").rglob("*satp*.csv")))
    late = log["t"] >= 30.0
    assert np.all(np.isfinite(log["z"])) and np.max(np.abs(log["z"][late] - log["z_d"][late])) < DEPTH_BOUND

    _hybridauv(env, tmp_path, "compare", "fig7_depth_sine", "--controllers", f"msc,{satp}", "--duration", "60",
               "--out", str(tmp_path / "compare"))
    compared = (tmp_path / "compare" / "metrics.csv").read_text()
    assert "satp" in compared and "msc" in compared

    _hybridauv(env, tmp_path, "montecarlo", "fig7_depth_sine", "--runs", "2", "--controllers", str(satp),
               "--duration", "30", "--workers", "0", "--vary", "mass=normal(0, 1%)", "--no-progress",
               "--out", str(tmp_path / "mc"))
    runs = list((tmp_path / "mc").rglob("*.csv"))
    assert runs and any("satp" in p.read_text() for p in runs)
