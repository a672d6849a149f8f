"""Static checks (gcc -fanalyzer, clang -Weverything, cppcheck + MISRA, stack use) and a short
libFuzzer run (ASan + UBSan) of the generated controller library; a few run-time contracts
the fuzzer found broken (issue 6)."""
import ctypes
import os
import re
import shutil

import numpy as np
import pytest

from ofmpc_gen.toolchain import fuzz, staticcheck
from ofmpc_gen.toolchain.binding import CController
from ofmpc_gen.toolchain.build import build_controller
from ofmpc_gen.design.build import build_design
from ofmpc_gen.certify.certificate import fixed_schedule
from ofmpc_gen.pipeline import render_all
from ofmpc_gen.codegen.writer import write_tree

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONTROLLERS = {"amb_1dof": ("amb_1dof", {}), "amb_cone": ("amb_cone", {}),
               "amb_cone_m5": ("amb_cone", {"M": 5, "name": "amb_cone_m5"})}
METHODS = ("ipm", "das")
FUZZ_RUNS, FUZZ_SECONDS = 10000, 12     # per controller and precision


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """Generated folders, made on first use."""
    made = {}

    def get(name, method="ipm"):
        if (name, method) not in made:
            plant, sets = CONTROLLERS[name]
            out = str(tmp_path_factory.mktemp(f"{name}_{method}") / name)
            rec = build_design(plant, sets)
            write_tree(out, render_all(rec, fixed_schedule(rec, 14, method=method)))
            made[(name, method)] = out
        return made[(name, method)]
    return get


def _need(tool):
    if shutil.which(tool) is None:
        pytest.skip(f"{tool} not installed (CI installs it: .ci/run)")


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("tool", ["gcc", "clang", "cppcheck"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_static_checks_clean(folders, name, tool, method):
    _need(tool)
    r = staticcheck.run_static_checks(folders(name, method), tools=(tool,))
    assert r["ok"], staticcheck.summary(r)
    if tool == "gcc":
        step = r["worst_stack"][f"{name}_step"]
        assert 0 < step["frame"] <= step["worst_chain"] <= 8192, step
        assert all(s["qualifier"] == "static" for p in r["stack"].values() for s in p.values())
    if tool == "cppcheck" and not any("MISRA" in s for s in r["skipped"]):
        assert set(r["deviations"]) <= set(staticcheck.MISRA_DEVIATIONS)
    assert set(r["accepted"]) <= set(staticcheck.CPPCHECK_SCOPED)
    if method == "ipm":
        assert not r["accepted"]


def test_static_checks_find_a_vla_a_null_dereference_and_recursion(folders, tmp_path):
    _need("gcc")
    out = str(tmp_path / "amb_1dof")
    shutil.copytree(folders("amb_1dof"), out, ignore=shutil.ignore_patterns("build"))
    with open(os.path.join(out, "amb_1dof.c"), "a", encoding="utf-8") as fh:
        fh.write("\nint amb_1dof_bad(int n);\nint amb_1dof_bad(int n)\n{\n"
                 "    double v[n];\n    v[0] = 1.0;\n    return (int)v[0];\n}\n"
                 "int amb_1dof_bad2(const int *p);\nint amb_1dof_bad2(const int *p)\n{\n"
                 "    if (p == NULL) {\n        return *p;\n    }\n    return 0;\n}\n"
                 "int amb_1dof_rec(const double *v, int n);\n"
                 "int amb_1dof_rec(const double *v, int n)\n{\n    if (n <= 0) {\n"
                 "        return 0;\n    }\n    return amb_1dof_rec(v, n / 2) + "
                 "amb_1dof_rec(v + 1, n - 1 - n / 2) + (v[0] > 0.0 ? 1 : 0);\n}\n")
    tools = tuple(t for t in ("gcc", "cppcheck") if shutil.which(t))
    r = staticcheck.run_static_checks(out, tools=tools)
    text = "\n".join(r["findings"])
    assert not r["ok"]
    assert "-Wvla" in text or "variable length array" in text, text
    assert "NULL" in text or "null" in text, text
    assert "call cycle (recursion) amb_1dof_rec -> amb_1dof_rec" in text, text
    if "cppcheck" in tools and not r["skipped"]:
        assert "misra-c2012-18.8" in text, text      # the VLA is no documented deviation
        assert "nullPointer" in text, text


def test_every_exception_is_documented():
    with open(os.path.join(ROOT, "docs", "static-analysis.md"), encoding="utf-8") as fh:
        doc = fh.read()
    for flag in staticcheck.CLANG_NO_WARN:
        assert f"`{flag}`" in doc, flag
    for rule in staticcheck.MISRA_DEVIATIONS:
        assert re.search(rf"\|\s*{re.escape(rule)}\s*\|", doc), f"MISRA rule {rule}"
    for ident in list(staticcheck.CPPCHECK_SUPPRESS) + list(staticcheck.CPPCHECK_SCOPED):
        assert f"`{ident}`" in doc, ident


@pytest.fixture(scope="module")
def fuzz_ok():
    if not fuzz.fuzzer_available():
        pytest.skip("clang with libFuzzer/ASan/UBSan not available (libclang-rt-dev)")


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_short_fuzz_run_finds_nothing(folders, fuzz_ok, name, precision, method):
    r = fuzz.run_fuzzer(folders(name, method), FUZZ_RUNS, FUZZ_SECONDS, precision)
    assert r["returncode"] == 0 and not r["crashes"], fuzz.summary(r) + r["log_tail"]
    assert r["executions"] >= 100, r


def test_fuzzer_catches_a_command_beyond_the_coil_limits(folders, fuzz_ok, tmp_path):
    out = str(tmp_path / "amb_cone")
    shutil.copytree(folders("amb_cone"), out, ignore=shutil.ignore_patterns("build"))
    src = os.path.join(out, "amb_cone.c")
    with open(src, encoding="utf-8") as fh:
        text = fh.read()
    broken = "u[i] = ws->z[i] * (real_t)3;"
    text = text.replace("u[i] = ws->z[i];", broken)
    assert broken in text
    with open(src, "w", encoding="utf-8") as fh:
        fh.write(text)
    r = fuzz.run_fuzzer(out, 20000, 20, "double")
    assert r["crashes"] and r["returncode"] != 0
    assert any("coil current" in v for v in r["violations"]), r["violations"]


@pytest.fixture(scope="module", params=METHODS)
def cone_c(folders, request):
    out = folders("amb_cone", request.param)
    for p in ("double", "float"):
        build_controller(out, p, example=False)
    return out


@pytest.mark.parametrize("precision", ["double", "float"])
def test_huge_finite_reference_gives_a_safe_command(cone_c, precision):
    """Fuzzer finding: r ~ 1e5 (float) / 1e39 (double) made u NaN and poisoned the estimate;
    such a reference is now a BAD_REFERENCE (beyond the physical range)."""
    c = CController(cone_c, precision)
    big = 1e37 if precision == "float" else 1e300
    for r in (np.full(c.nr, big), np.full(c.nr, -1.5e5)):
        c.reset()
        u, info = c.step(np.zeros(c.ny), r)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(info.xhat)), (r, u)
        assert c.statuses[-1] & 4          # BAD_REFERENCE: the last valid (zero) one is used
        for _ in range(5):
            u, info = c.step(np.zeros(c.ny), np.zeros(c.nr))
        assert np.all(np.isfinite(info.xhat)) and np.all(np.isfinite(info.dhat))
        assert np.all(np.isfinite(info.xt)) and np.all(np.isfinite(info.ut))


def test_null_reference_means_zero(cone_c):
    """r = NULL is the zero reference (header, docs, Python), also after a non-zero r."""
    a, b = CController(cone_c), CController(cone_c)
    y = np.full(a.ny, 1e-5)
    r = np.full(a.nr, 1e-4)
    a.step(y, r)
    b.step(y, r)
    ua, _ = a.step(y, None)
    ub, _ = b.step(y, np.zeros(b.nr))
    np.testing.assert_array_equal(ua, ub)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_long_dropout_then_recovery(cone_c, precision):
    c = CController(cone_c, precision)
    for _ in range(50):
        c.step(np.full(c.ny, 1.2e-4))
    for _ in range(20000):
        u, info = c.step(np.full(c.ny, np.nan))
        assert c.statuses[-1] & 2
    assert np.all(np.isfinite(info.xhat)) and np.all(np.abs(info.xhat) < 1e3)
    for _ in range(20):
        u, info = c.step(np.zeros(c.ny))
    assert np.all(np.isfinite(u)) and (c.statuses[-1] & 2) == 0


@pytest.mark.parametrize("precision", ["double", "float"])
def test_qp_solve_with_huge_finite_gradient_stays_finite(cone_c, precision):
    """QP finding 1 (docs/static-analysis.md): z was NaN for finite |g| > ~1/eps."""
    c = CController(cone_c, precision)
    from ofmpc_gen.codegen.abi import symbol
    solve = getattr(c.lib, symbol(c.name, "qp_solve", precision))
    nv = c.nu * build_design("amb_cone", {}).M
    g = np.array([((i % 3) - 0.5) for i in range(nv)], dtype=c.dtype)
    g *= 1e9 if precision == "float" else 1e17
    z = np.zeros(nv, dtype=c.dtype)
    solve(c._wsp(), g.ctypes.data_as(ctypes.c_void_p), z.ctypes.data_as(ctypes.c_void_p))
    assert np.all(np.isfinite(z)), z
    d = build_design("amb_cone", {})
    i = np.asarray(d.coil.i0)[:, None] + np.asarray(d.coil.Ku) @ z.reshape(-1, c.nu).T
    tol = 1e-5 if precision == "float" else 1e-12
    assert np.all(i <= d.coil.i_max + tol) and np.all(i >= d.coil.i_min - tol), i


def test_the_scheduler_of_a_scheduled_folder_is_clean(tmp_path):
    import shutil
    from ofmpc_gen.toolchain.scheduled import scheduler_static_check
    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                       "generated", "amb_flywheel")
    fly = tmp_path / "amb_flywheel"
    shutil.copytree(src, fly, ignore=shutil.ignore_patterns("build"))
    res = scheduler_static_check(str(fly))
    assert res["ok"], res["findings"]
    assert "gcc" in res["tools"]


def test_a_one_cell_schedule_has_a_clean_scheduler(tmp_path):
    """amb_cone over its speed range needs one cell (as the seed found): the scheduler
    then has no switching, and cppcheck found the dead paths of the general code
    (CELL_HI[-1], a switch with only a default)."""
    import shutil
    import subprocess
    import sys
    from ofmpc_gen.toolchain.scheduled import scheduler_static_check
    if shutil.which("gcc") is None or shutil.which("cppcheck") is None:
        pytest.skip("gcc / cppcheck not installed (CI installs them: .ci/run)")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = str(tmp_path / "cone")
    subprocess.run([sys.executable, os.path.join(root, "cli.py"), "generate", "amb_cone",
                    "--schedule", "omega", "--out", out], check=True, capture_output=True)
    res = scheduler_static_check(out)
    assert res["ok"], res["findings"]
    assert {"gcc", "cppcheck"} <= set(res["tools"])


def test_every_check_sets_the_precision_both_ways():
    """A --float folder defaults to float: the double passes must say -D<NAME>_USE_DOUBLE."""
    from ofmpc_gen.toolchain.staticcheck import _defines
    assert _defines("amb_cone", "double") == ["-DAMB_CONE_USE_DOUBLE"]
    assert _defines("amb_cone", "float") == ["-DAMB_CONE_USE_FLOAT"]


@pytest.mark.parametrize("precision", ["double", "float"])
def test_fuzzing_a_plant_with_an_operating_point_and_constrained_targets(fuzz_ok, tmp_path,
                                                                          precision):
    """thermal2: y0, r0, u0 not zero (values drawn around them, the output checked as
    u0 + du), and the target QP in the step; uncertified counts suffice for the properties."""
    from conftest import THERMAL
    d = build_design(THERMAL)
    out = str(tmp_path / "thermal2")
    write_tree(out, render_all(d, fixed_schedule(d, 8, method="das")))
    r = fuzz.run_fuzzer(out, FUZZ_RUNS, FUZZ_SECONDS, precision)
    assert r["returncode"] == 0 and not r["crashes"], fuzz.summary(r) + r["log_tail"]
    assert r["executions"] >= 100, r
