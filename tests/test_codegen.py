"""Generated controller: render, compile (strict, both precisions), bind, compare with Python."""
import os
import shutil
import subprocess

import numpy as np
import pytest

from ofmpc_gen.toolchain.binding import CController
from ofmpc_gen.toolchain.build import build_controller
from ofmpc_gen.codegen.controller import check_generatable
from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.design.build import build_design
from ofmpc_gen.errors import DesignError
from ofmpc_gen.certify.certificate import fixed_schedule
from ofmpc_gen.pipeline import render_all
from ofmpc_gen.sim.simulate import simulate
from ofmpc_gen.codegen.writer import write_tree



VARIANTS = {"amb_cone": ("amb_cone", {}), "amb_1dof": ("amb_1dof", {}),
            # the seed's experimental controller (Fig. 4.10 a): OF-MPC + reduced observer
            "cone_reduced": ("amb_cone", {"observer": "reduced", "alpha": 0.2,
                                          "name": "cone_ro"}),
            "cone_current": ("amb_cone", {"estimator": "current", "name": "cone_cur"})}


@pytest.fixture(scope="module", params=list(VARIANTS))
def built(request, tmp_path_factory):
    plant, sets = VARIANTS[request.param]
    d = build_design(plant, sets)
    out = str(tmp_path_factory.mktemp(request.param) / "ctrl")
    write_tree(out, render_all(d, fixed_schedule(d, 14, method="ipm")))
    builds = {p: build_controller(out, p) for p in ("double", "float")}
    return d, out, builds


def test_float_default_header(tmp_path):
    d = build_design("amb_1dof", {})
    out = str(tmp_path / "f")
    write_tree(out, render_all(d, fixed_schedule(d, 14, method="ipm"), default_float=True))
    probe = tmp_path / "probe.c"
    probe.write_text('#include "amb_1dof.h"\n'
                     'typedef char is_float[sizeof(amb_1dof_real) == sizeof(float) ? 1 : -1];\n')
    subprocess.run(["cc", "-std=c99", "-Werror", "-I", out, "-c", str(probe), "-o",
                    str(tmp_path / "p.o")], check=True)
    probe.write_text('#include "amb_1dof.h"\n'
                     'typedef char is_double[sizeof(amb_1dof_real) == sizeof(double) ? 1 : -1];\n')
    subprocess.run(["cc", "-std=c99", "-Werror", "-DAMB_1DOF_USE_DOUBLE", "-I", out, "-c",
                    str(probe), "-o", str(tmp_path / "p.o")], check=True)
    b = build_controller(out, "double", example=False)   # -D..._USE_DOUBLE wins
    assert b.imports == ["sqrt"]


def test_render_is_deterministic():
    d = build_design("amb_cone", {"M": 3})
    d3 = build_design("amb_cone", {"M": 3})
    a, b = render_all(d, fixed_schedule(d, 14, method="ipm")), render_all(d3, fixed_schedule(d3, 14, method="ipm"))
    assert a == b
    assert {"amb_cone.h", "amb_cone.c", "amb_cone_data.c", "amb_cone_qp.c", "amb_cone_plant.c",
            "amb_cone_config.h",
            "amb_cone_plant_model.c", "example_main.c", "Makefile", "amb_cone.cmake",
            "design.json", "certificate.json"} <= set(a)


def test_library_imports_only_sqrt(built):
    d, out, builds = built
    assert builds["double"].imports == ["sqrt"]
    assert builds["float"].imports == ["sqrtf"]


def test_every_exported_symbol_is_prefixed(built):
    d, out, builds = built
    nm = subprocess.run(["nm", "-g", "--defined-only", builds["double"].library.static_lib],
                        capture_output=True, text=True, check=True).stdout
    syms = [line.split()[-1] for line in nm.splitlines() if len(line.split()) == 3]
    assert syms and all(s.startswith(d.name + "_") for s in syms), syms


@pytest.mark.skipif(shutil.which("clang") is None, reason="clang not installed")
def test_strict_flags_with_clang(built):
    d, out, _ = built
    for prec in ("double", "float"):
        build_controller(out, prec, cc="clang", example=False)


def test_example_runs_and_settles(built):
    d, out, builds = built
    run = subprocess.run([builds["double"].example], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0
    last = run.stdout.strip().splitlines()[-1]
    assert last.startswith("final |y0|")
    assert float(last.split("=")[1].split("um")[0]) < 1.0


def test_generated_makefile_builds(built):
    d, out, _ = built
    if shutil.which("make") is None:
        pytest.skip("make not installed")
    subprocess.run(["make", "-s", "all", "float"], cwd=out, check=True, capture_output=True)
    assert os.path.isfile(os.path.join(out, f"lib{d.name}.a"))
    subprocess.run(["make", "-s", "clean"], cwd=out, check=True)


def test_compiled_controller_equals_python_reference_in_closed_loop(built):
    d, out, _ = built
    x0 = d.plant.x0.copy()
    x0[:d.plant.ny] = -0.3 * d.plant.output_scale
    kick = np.array([2.0, 2.0, 2.0, 0.02, 0.02])[:d.plant.nd]   # N, N, N, N m, N m
    pulse = lambda t: (kick if 0.05 <= t < 0.052 else np.zeros(d.plant.nd))
    kw = dict(x0=x0, disturbance=pulse, noise=0.01 * float(d.plant.output_scale[0]), seed=5)
    rc = simulate(d.plant, CController(out), d.Ts, 600, **kw)
    rp = simulate(d.plant, ReferenceController(d), d.Ts, 600, **kw)
    assert np.max(np.abs(rc.u - rp.u)) <= 1e-6
    assert np.max(np.abs(rc.x - rp.x)) <= 1e-9
    assert np.max(np.abs(rc.y)) < 0.5 * d.plant.output_scale[0]   # a real, stable run
    i = rc.coil_currents(d.coil)
    assert i.max() <= d.coil.i_max + 1e-12
    if d.coil.i_min is not None:
        assert i.min() >= d.coil.i_min - 1e-12


def test_float_build_tracks_double(built):
    d, out, _ = built
    x0 = d.plant.x0.copy()
    x0[:d.plant.ny] = -0.2 * d.plant.output_scale
    rd = simulate(d.plant, CController(out, "double"), d.Ts, 400, x0=x0)
    rf = simulate(d.plant, CController(out, "float"), d.Ts, 400, x0=x0)
    assert np.max(np.abs(rf.u - rd.u)) < 1e-2
    assert np.max(np.abs(rf.y - rd.y)) < 0.1e-6    # 0.1 um


def test_bad_measurement_is_flagged_and_output_stays_feasible(built):
    d, out, _ = built
    c = CController(out)
    y = np.zeros(d.model.ny)
    u, _ = c.step(y)
    y_bad = y.copy()
    y_bad[0] = np.nan
    u2, _ = c.step(y_bad)
    assert c.statuses[-1] & 2
    assert np.all(np.isfinite(u2))
    i = d.coil.i0 + d.coil.Ku @ u2
    assert np.all(i <= d.coil.i_max + 1e-12)
    u3, info = c.step(y)
    assert c.statuses[-1] & 2 == 0 and np.all(np.isfinite(info.xhat))
    y_far = y.copy()
    y_far[-1] = 1.5 * d.plant.output_scale[-1]     # beyond the air gap: a sensor fault
    c.step(y_far)
    assert c.statuses[-1] & 8
    c.step(y, np.full(d.model.ny, np.inf))
    assert c.statuses[-1] & 4
    c.step(y, 2.0 * d.plant.output_scale)          # a reference the rotor cannot reach
    assert c.statuses[-1] & 4


@pytest.mark.parametrize("sets, field", [({"y_min": -1e-4}, "y_max"),
                                         ({"y_max": 1e-4}, "y_min"),
                                         ({"y_max": 1e-4, "y_min": -1e-4}, "y_horizon")])
def test_unsupported_options_are_refused(sets, field):
    """A one-sided output band names the missing side; the cone's 30 constrained steps
    (150 row pairs) outgrow the solver's slots and name y_horizon."""
    with pytest.raises(DesignError) as exc:
        check_generatable(build_design("amb_cone", sets))
    assert exc.value.field == field


def test_writer_refuses_foreign_files_and_keeps_them(tmp_path):
    d = build_design("amb_1dof", {})
    out = tmp_path / "ctrl"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(DesignError) as exc:
        write_tree(str(out), render_all(d, fixed_schedule(d, 14, method="ipm")))
    assert exc.value.field == "--out"
    assert os.listdir(out) == ["notes.txt"]


def test_writer_replaces_its_own_output_atomically(tmp_path):
    d = build_design("amb_1dof", {})
    out = tmp_path / "ctrl"
    write_tree(str(out), render_all(d, fixed_schedule(d, 14, method="ipm")))
    (out / "build").mkdir()
    (out / "build" / "keep.o").write_text("x")
    d1 = build_design("amb_1dof", {"N": 10, "M": 10})
    files = render_all(d1, fixed_schedule(d1, 14, method="ipm"))
    write_tree(str(out), files)
    assert (out / "build" / "keep.o").exists()
    assert (out / "design.json").read_text() == files["design.json"]
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".ofmpc")]


def test_current_estimate_form_in_c_matches_python(tmp_path):
    from ofmpc_gen.certify.closed_loop import envelope_run
    d = build_design("amb_cone", {"estimator": "current"})
    out = str(tmp_path / "cur")
    write_tree(out, render_all(d, fixed_schedule(d, 14, method="ipm")))
    build_controller(out, "double", example=False)
    rc = envelope_run(d, CController(out), 400, 3)
    rp = envelope_run(d, ReferenceController(d), 400, 3)
    assert np.max(np.abs(rc.u - rp.u)) <= 1e-6
    assert np.max(np.abs(rc.x - rp.x)) <= 1e-9
