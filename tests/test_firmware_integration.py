"""Drop-in integration of a generated folder into a firmware build (issue 11): C++ callers,
two controllers in one image, the precision guard, precision mismatches failing at link time,
and the generated Makefile / CMake snippet building for the host and cross-compiling."""
import os
import shutil
import subprocess

import pytest

from conftest import ROOT

GEN = os.path.join(ROOT, "generated")
ARM = shutil.which("arm-none-eabi-gcc")
M4F = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]


def _copy(name, tmp_path):
    out = tmp_path / name
    shutil.copytree(os.path.join(GEN, name), out, ignore=shutil.ignore_patterns("build"))
    return out


def _make(folder, *args):
    return subprocess.run(["make", "-s", "-C", str(folder), *args], capture_output=True,
                          text=True, timeout=300)


MAIN = r"""
#include "amb_cone.h"
#include "amb_1dof.h"
int main(void) {
    static amb_cone_workspace a;
    static amb_1dof_workspace b;
    amb_cone_real ya[AMB_CONE_NY] = {0}, ua[AMB_CONE_NU];
    amb_1dof_real yb[AMB_1DOF_NY] = {0}, ub[AMB_1DOF_NU];
    amb_cone_init(&a);
    amb_1dof_init(&b);
    return amb_cone_step(&a, ya, 0, ua) | amb_1dof_step(&b, yb, 0, ub);
}
"""


def test_two_controllers_link_into_one_program_from_c_and_from_cpp(tmp_path):
    cone, onedof = _copy("amb_cone", tmp_path), _copy("amb_1dof", tmp_path)
    for f in (cone, onedof):
        r = _make(f, "lib" + f.name + ".a")
        assert r.returncode == 0, r.stderr
    libs = [str(cone / "libamb_cone.a"), str(onedof / "libamb_1dof.a"), "-lm"]
    for compiler, src in (("gcc", "main.c"), ("g++", "main.cpp")):
        if shutil.which(compiler) is None:
            pytest.skip(f"{compiler} not installed")
        (tmp_path / src).write_text(MAIN)
        exe = str(tmp_path / ("prog_" + compiler))
        flags = ["-std=c++11"] if compiler == "g++" else ["-std=c99"]
        r = subprocess.run([compiler, *flags, "-Wall", "-Werror", f"-I{cone}", f"-I{onedof}",
                            str(tmp_path / src), "-o", exe, *libs], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert subprocess.run([exe], timeout=60).returncode in (0, 1)


def test_a_caller_of_the_other_precision_fails_to_link(tmp_path):
    cone = _copy("amb_cone", tmp_path)
    assert _make(cone, "float").returncode == 0
    main = tmp_path / "main.c"
    main.write_text('#include "amb_cone.h"\nint main(void) { static amb_cone_workspace w;\n'
                    '    amb_cone_init(&w); return 0; }\n')
    r = subprocess.run(["gcc", "-std=c99", f"-I{cone}", str(main), str(cone / "libamb_cone_float.a"),
                        "-lm", "-o", str(tmp_path / "p")], capture_output=True, text=True)
    assert r.returncode != 0 and "amb_cone_init_f64" in r.stderr
    r = subprocess.run(["gcc", "-std=c99", "-DAMB_CONE_USE_FLOAT", f"-I{cone}", str(main),
                        str(cone / "libamb_cone_float.a"), "-lm", "-o", str(tmp_path / "p")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@pytest.mark.skipif(ARM is None, reason="arm-none-eabi-gcc not installed")
def test_double_on_a_single_precision_fpu_is_refused_unless_allowed(tmp_path):
    src = os.path.join(GEN, "amb_cone", "amb_cone.c")
    base = [ARM, *M4F, "-std=c99", "-c", src, "-o", str(tmp_path / "x.o")]
    r = subprocess.run(base, capture_output=True, text=True)
    assert r.returncode != 0 and "AMB_CONE_USE_FLOAT" in r.stderr and "#error" in r.stderr
    assert subprocess.run(base + ["-DAMB_CONE_USE_FLOAT"], capture_output=True).returncode == 0
    assert subprocess.run(base + ["-DAMB_CONE_ALLOW_SOFT_DOUBLE"],
                          capture_output=True).returncode == 0
    m7 = [ARM, "-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv5-d16", "-std=c99",
          "-c", src, "-o", str(tmp_path / "y.o")]
    assert subprocess.run(m7, capture_output=True).returncode == 0   # double FPU: fine


@pytest.mark.skipif(ARM is None, reason="arm-none-eabi-gcc not installed")
def test_generated_makefile_cross_compiles_without_edits(tmp_path):
    cone = _copy("amb_cone", tmp_path)
    r = _make(cone, "CROSS=arm-none-eabi-", "ARCH=" + " ".join(M4F), "float")
    assert r.returncode == 0, r.stderr
    nm = subprocess.run(["arm-none-eabi-nm", "-u", str(cone / "libamb_cone_float.a")],
                        capture_output=True, text=True).stdout.split()
    imports = {s for s in nm if not s.endswith(":") and s != "U" and not s.startswith("amb_cone_")}
    assert imports <= {"memcpy", "memset"}, imports   # sqrtf became the FPU instruction


def test_generated_makefile_builds_and_runs_the_host_example(tmp_path):
    cone = _copy("amb_cone", tmp_path)
    r = _make(cone)
    assert r.returncode == 0, r.stderr
    out = subprocess.run([str(cone / "example")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "final |y0|" in out.stdout


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_cmake_snippet_builds_a_float_firmware_target(tmp_path):
    cone = _copy("amb_cone", tmp_path)
    (tmp_path / "main.c").write_text('#include "amb_cone.h"\nint main(void) { static '
                                     'amb_cone_workspace w; amb_cone_real y[AMB_CONE_NY] = {0}, '
                                     'u[AMB_CONE_NU];\n amb_cone_init(&w); '
                                     'return amb_cone_step(&w, y, 0, u) & 2; }\n')
    (tmp_path / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(app C)\nset(AMB_CONE_USE_FLOAT ON)\n"
        f"include({cone}/amb_cone.cmake)\nadd_executable(app main.c)\n"
        "target_link_libraries(app PRIVATE amb_cone)\n")
    b = tmp_path / "build"
    for cmd in (["cmake", "-S", str(tmp_path), "-B", str(b), "-DCMAKE_BUILD_TYPE=Release"],
                ["cmake", "--build", str(b)]):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
    assert subprocess.run([str(b / "app")], timeout=60).returncode == 0


SCHED_MAIN = r"""
#include "amb_flywheel.h"
int main(void) {
    static amb_flywheel_workspace ws;
    amb_flywheel_real y[AMB_FLYWHEEL_NY] = {0}, u[AMB_FLYWHEEL_NU];
    int k, flags = 0;
    amb_flywheel_init(&ws);
    for (k = 0; k < 40; ++k) {   /* a ramp over the whole range: every cell */
        amb_flywheel_real w = (amb_flywheel_real)(AMB_FLYWHEEL_HI * k / 39.0);
        flags |= amb_flywheel_step(&ws, y, 0, w, u);
    }
    return (amb_flywheel_active_cell(&ws) == AMB_FLYWHEEL_NCELL - 1 && !(flags & 1)) ? 0 : 3;
}
"""


def test_the_scheduled_folder_builds_with_its_makefile_cross_and_links_from_cpp(tmp_path):
    fly = _copy("amb_flywheel", tmp_path)
    r = _make(fly, "CROSS=arm-none-eabi-", "ARCH=" + " ".join(M4F), "float")
    if shutil.which("arm-none-eabi-gcc") is not None:
        assert r.returncode == 0, r.stderr
        assert (fly / "libamb_flywheel_float.a").is_file()
    _make(fly, "clean")
    r = _make(fly, "float")                      # host float library, strict flags
    assert r.returncode == 0, r.stderr
    for compiler, src, std in (("gcc", "main.c", "-std=c99"), ("g++", "main.cpp", "-std=c++11")):
        if shutil.which(compiler) is None:
            continue
        (tmp_path / src).write_text(SCHED_MAIN)
        exe = str(tmp_path / ("sched_" + compiler))
        r = subprocess.run([compiler, std, "-Wall", "-Werror", "-DAMB_FLYWHEEL_USE_FLOAT",
                            f"-I{fly}", str(tmp_path / src), "-o", exe,
                            str(fly / "libamb_flywheel_float.a"), "-lm"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert subprocess.run([exe], timeout=60).returncode == 0
    # a double caller against the float library does not link (the symbols carry the precision)
    (tmp_path / "d.c").write_text(SCHED_MAIN)
    r = subprocess.run(["gcc", "-std=c99", f"-I{fly}", str(tmp_path / "d.c"), "-o",
                        str(tmp_path / "d"), str(fly / "libamb_flywheel_float.a"), "-lm"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "amb_flywheel_step_f64" in r.stderr


def test_the_scheduled_cmake_snippet_builds_a_float_target(tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    fly = _copy("amb_flywheel", tmp_path)
    (tmp_path / "main.c").write_text(SCHED_MAIN)
    (tmp_path / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(app C)\nset(AMB_FLYWHEEL_USE_FLOAT ON)\n"
        f"include({fly}/amb_flywheel.cmake)\nadd_executable(app main.c)\n"
        "target_link_libraries(app PRIVATE amb_flywheel)\n")
    b = tmp_path / "build"
    for cmd in (["cmake", "-S", str(tmp_path), "-B", str(b), "-DCMAKE_BUILD_TYPE=Release"],
                ["cmake", "--build", str(b)]):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
    assert subprocess.run([str(b / "app")], timeout=60).returncode == 0


@pytest.mark.skipif(ARM is None, reason="arm-none-eabi-gcc not installed")
def test_a_scheduled_folder_generated_with_float_builds_float_by_default(tmp_path):
    """generate --schedule --float: plain 'make' for the M4F is float in the scheduler and
    every cell (no soft-double #error, _f32 symbols); the toolchain's double build, with the
    macros explicit, is double.  The cells have constrained targets: their target QPs are
    in the Makefile and the toolchain's sources (an undefined symbol otherwise)."""
    from ofmpc_gen.design.scheduled import ScheduleSettings
    from ofmpc_gen.schedule.generate import generate_scheduled, parse_schedule
    from ofmpc_gen.toolchain.scheduled import build_scheduled
    out = tmp_path / "cone_sf"
    var, lo, hi = parse_schedule("amb_cone", "omega")
    sets = {"name": "cone_sf", "M": 1, "target": "constrained", "target_share": 0.5}
    generate_scheduled(ScheduleSettings("amb_cone", sets, var, lo, hi, default_float=True),
                       str(out))
    r = _make(out, "CROSS=arm-none-eabi-", "ARCH=" + " ".join(M4F))
    assert r.returncode == 0, r.stderr
    syms = subprocess.run(["arm-none-eabi-nm", "-g", "--defined-only", str(out / "libcone_sf.a")],
                          capture_output=True, text=True).stdout
    assert "cone_sf_step_f32" in syms and "cone_sf_s0_step_f32" in syms and "_f64" not in syms
    assert "cone_sf_s0_tq_qp_das_solve_f32" in syms
    lib = build_scheduled(str(out), "double")
    nm = subprocess.run(["nm", "-D", "--defined-only", lib.shared_lib], capture_output=True,
                        text=True).stdout
    assert "cone_sf_step_f64" in nm and "_f32" not in nm
