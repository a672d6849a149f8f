"""Speed-scheduled OF-MPC (issue 14, part 2): the grid is chosen from the data and every cell
passes its checks; the cell choice has hysteresis and defined answers for bad values; the
generated scheduler (generated/amb_flywheel) equals its Python statement over a run-up on
the nonlinear plant, cell switches included; bad settings are refused with one line."""
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from ofmpc_gen.codegen.abi import SCHEDULE_FLAGS, codes
from ofmpc_gen.design.record import load_record
from ofmpc_gen.errors import DesignError
from ofmpc_gen.schedule import Cell, ScheduleGrid, choose_grid, schedule_index
from ofmpc_gen.design.scheduled import load_schedule
from ofmpc_gen.schedule.generate import parse_schedule
from ofmpc_gen.design.scheduled import ScheduledReference
from ofmpc_gen.schedule.verify import runup_agreement
from ofmpc_gen.toolchain.scheduled import ScheduledCController, build_scheduled

GEN = os.path.join(ROOT, "generated", "amb_flywheel")
RPM = math.pi / 30.0
BAD = codes(SCHEDULE_FLAGS)["BAD_SCHEDULE"]


@pytest.fixture(scope="module")
def flywheel_grid():
    _, lo, hi = parse_schedule("amb_flywheel", "omega")      # the plant's declared range
    assert (lo, hi) == (0.0, pytest.approx(30000 * RPM))
    return choose_grid("amb_flywheel", {}, "omega", lo, hi)


def test_flywheel_grid_covers_the_range_and_every_cell_passes(flywheel_grid):
    grid, designs = flywheel_grid
    assert len(grid.cells) >= 2 and len(designs) == len(grid.cells)
    assert grid.lo == 0.0 and grid.hi == pytest.approx(30000 * RPM)
    for a, b in zip(grid.cells[:-1], grid.cells[1:]):
        assert a.hi == b.lo                                   # adjacent, no gap
    for c, d in zip(grid.cells, designs):
        assert c.lo < c.at < c.hi and d.plant.w0[grid.w_index] == c.at
        assert len(c.probes) == 5
        assert c.worst_model_error <= grid.model_tol
        assert c.worst_radius < 1.0 and c.worst_peak_dB < 9.5   # ISO zone A in the cell
        # the probes reach past both edges by the hysteresis band (inside the range)
        assert min(p.value for p in c.probes) == max(grid.lo, c.lo - grid.hysteresis)
        assert max(p.value for p in c.probes) == min(grid.hi, c.hi + grid.hysteresis)


def test_one_design_for_the_flywheel_is_refused_with_its_cause():
    # the standstill design loses stability inside the range: a single cell cannot pass
    with pytest.raises(DesignError) as e:
        choose_grid("amb_flywheel", {}, "omega", 0.0, 30000 * RPM, max_cells=1)
    assert "unstable" in e.value.message or "peak" in e.value.message
    assert "schedule_tol" in e.value.message


def test_the_cone_needs_one_cell_as_the_seed_found():
    grid, _ = choose_grid("amb_cone", {}, "omega", 0.0, 20000 * RPM)
    assert len(grid.cells) == 1 and grid.cells[0].worst_peak_dB < 9.5


def test_a_tighter_model_tolerance_gives_more_cells(flywheel_grid):
    grid, _ = flywheel_grid
    tight, _ = choose_grid("amb_flywheel", {}, "omega", 0.0, 30000 * RPM, model_tol=0.05)
    assert len(tight.cells) > len(grid.cells)
    assert all(c.worst_model_error <= 0.05 for c in tight.cells)


def _grid3():
    cells = (Cell(0.0, 10.0, 5.0), Cell(10.0, 20.0, 15.0), Cell(20.0, 30.0, 25.0))
    return ScheduleGrid("omega", 0, "rad/s", cells, 0.5, 0.1, 9.5)


def test_select_has_hysteresis_and_defined_answers_for_bad_values():
    g = _grid3()
    assert g.start_cell(9.99) == 0 and g.start_cell(10.0) == 1 and g.start_cell(99.0) == 2
    assert g.select(10.4, 0) == (0, False)     # inside the band: hold
    assert g.select(10.6, 0) == (1, False)     # past it: switch
    assert g.select(9.6, 1) == (1, False)      # back inside the band: hold
    assert g.select(9.4, 1) == (0, False)
    assert g.select(29.0, 0) == (2, False)     # a jump over a cell
    assert g.select(float("nan"), 1) == (1, True)
    assert g.select(31.0, 0) == (2, True)      # beyond the range: end cell, flagged
    assert g.select(30.4, 2) == (2, False)     # inside the widened range: not flagged
    assert g.select(-1.0, 2) == (0, True)


def test_a_parameter_that_is_no_runtime_input_is_refused():
    from ofmpc_gen.design.plants import get_plant
    with pytest.raises(DesignError) as e:
        schedule_index(get_plant("amb_flywheel"), {}, "Jp")
    assert "run-time inputs w" in e.value.message
    with pytest.raises(DesignError) as e:
        schedule_index(get_plant("amb_flywheel"), {}, "speed")
    assert "not a parameter" in e.value.message


@pytest.mark.parametrize("args,needle", [
    (["--schedule", "Jp"], "run-time inputs w"),
    (["--schedule", "omega=5:1"], "lo < hi"),
    (["--schedule", "omega=a:b"], "VAR=LO:HI"),
    (["--schedule", "omega", "--method", "das"], "drop --controller"),
    (["--schedule", "omega", "--schedule-tol", "1.5"], "schedule_tol"),
])
def test_bad_schedule_settings_are_one_line_exit_2(tmp_path, args, needle):
    res = subprocess.run([sys.executable, os.path.join(ROOT, "cli.py"), "generate",
                          "amb_flywheel", "--out", str(tmp_path / "x"), *args],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if not ln.startswith("[")]
    assert len(lines) == 1 and needle in lines[0], res.stderr


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("sched") / "amb_flywheel"
    shutil.copytree(GEN, out, ignore=shutil.ignore_patterns("build"))
    for prec in ("double", "float"):          # strict flags, both precisions
        build_scheduled(str(out), prec)
    return str(out)


def test_the_checked_in_schedule_is_the_grid_chosen_today():
    from ofmpc_gen.schedule.generate import checked_in_settings
    st = checked_in_settings("amb_flywheel")
    _, grid, data = load_schedule(GEN)
    fresh, _ = choose_grid(st.plant, st.overrides, st.variable, st.lo, st.hi)
    assert [(c.lo, c.hi, c.at) for c in grid.cells] == [(c.lo, c.hi, c.at) for c in fresh.cells]
    assert len(data["cells"]) == len(grid.cells)


def test_compiled_scheduler_equals_its_python_statement_over_a_runup(built):
    rep = runup_agreement(built, seconds=0.35)
    assert rep["ok"], rep
    assert rep["cells_visited"] == list(range(len(load_schedule(built)[1].cells)))
    assert rep["switches"] == rep["switches_python"] >= 2
    assert rep["max_du"] <= 1e-6 and rep["not_converged"] == 0
    assert rep["in_region"] == 1.0      # every period inside the active cell's certified region


def test_bad_speed_sets_the_flag_and_keeps_a_defined_cell(built):
    _, grid, data = load_schedule(built)
    recs = [load_record(os.path.join(built, c["name"])) for c in data["cells"]]
    y = np.zeros(recs[0].model.ny)
    c, p = ScheduledCController(built), ScheduledReference(grid, recs)
    top = grid.hi + 10 * grid.hysteresis
    for w in (grid.cells[1].at, float("nan"), top, grid.cells[0].at, -0.5 * grid.hysteresis,
              -2.0 * grid.hysteresis):
        uc, _ = c.step(y, None, [w])
        up, _ = p.step(y, None, [w])
        assert np.max(np.abs(uc - up)) <= 1e-9
        assert c.cells[-1] == p.active
        bad = (not math.isfinite(w)) or w > grid.hi + grid.hysteresis \
            or w < grid.lo - grid.hysteresis
        assert bool(c.statuses[-1] & BAD) == bad == p.schedule_fault
    assert c.cells == [1, 1, len(grid.cells) - 1, 0, 0, 0]


def test_before_the_first_step_nothing_is_active_and_nan_starts_cell_0(built):
    c = ScheduledCController(built)
    assert c._cell(c._wsp()) == -1
    xa = np.ones(c.nxa)
    c._est(c._wsp(), xa)
    assert np.all(xa == 0.0)
    c.step(np.zeros(c.ny), None, [float("nan")])
    assert c.cells == [0] and c.statuses[-1] & BAD


def test_the_checked_in_scheduled_folder_is_current_and_a_change_is_found(tmp_path):
    from ofmpc_gen.pipeline import checked_in_root
    from ofmpc_gen.schedule.generate import check_scheduled
    assert check_scheduled(checked_in_root()) == []
    root = tmp_path / "gen"
    shutil.copytree(GEN, root / "amb_flywheel", ignore=shutil.ignore_patterns("build"))
    cell_c = root / "amb_flywheel" / "amb_flywheel_s3" / "amb_flywheel_s3.c"
    cell_c.write_text(cell_c.read_text() + "\n")
    (root / "amb_flywheel" / "stray.txt").write_text("x")
    problems = check_scheduled(str(root))
    assert "amb_flywheel/amb_flywheel_s3/amb_flywheel_s3.c" in problems
    assert "amb_flywheel/stray.txt (not generated)" in problems


def test_the_cells_run_one_common_count_that_each_certificate_scanned():
    import json
    _, grid, data = load_schedule(GEN)
    counts = {p: {c["counts"][p]["iterations"] for c in data["cells"]}
              for p in ("double", "float")}
    assert data["common_counts"] and all(len(v) == 1 for v in counts.values())
    for c in data["cells"]:
        with open(os.path.join(GEN, c["name"], "certificate.json")) as fh:
            cert = json.load(fh)
        for p in ("double", "float"):
            e = cert[p]
            k = e["iterations"]
            assert e.get("certified_iterations", k) <= k
            hit = [s for s in e["scan"] if s["iterations"] == k]
            assert hit and hit[0]["max_du0"] <= e["tol_du0"]


def test_common_counts_leaves_a_count_no_certificate_scanned():
    import json
    from ofmpc_gen.certify.certificate import Certification
    from ofmpc_gen.schedule.generate import common_counts
    _, _, data = load_schedule(GEN)
    recs, certs = [], []
    for c in data["cells"][:2]:
        recs.append(load_record(os.path.join(GEN, c["name"])))
        with open(os.path.join(GEN, c["name"], "certificate.json")) as fh:
            certs.append(Certification(json.load(fh)))
    bumped = json.loads(json.dumps(certs[0].data))
    bumped["float"]["iterations"] = bumped["float"]["iterations"] + 50   # beyond every scan
    out = common_counts([Certification(bumped), certs[1]], recs)
    assert out[1].data["float"]["iterations"] == certs[1].data["float"]["iterations"]


def test_no_field_is_read_before_it_is_written_across_switches(built):
    # fill the workspace with junk before init: every output must equal the zero-filled
    # run bit for bit (the scheduler neither inits a cell at a switch nor reads stale data)
    import ctypes
    _, grid, _ = load_schedule(built)
    speeds = [c.at for c in grid.cells] + [grid.cells[2].at, grid.cells[-1].at, 0.0]
    rng = np.random.default_rng(3)
    ys = rng.normal(scale=2e-5, size=(len(speeds) * 3, 5))
    outs = []
    for junk in (0x00, 0xA5):
        c = ScheduledCController(built)
        ctypes.memset(c.ws, junk, ctypes.sizeof(c.ws))
        c.reset()
        outs.append(np.array([c.step(y, None, [speeds[k // 3]])[0]
                              for k, y in enumerate(ys)]))
        assert len(set(c.cells)) == len(grid.cells)
    assert np.array_equal(outs[0], outs[1])
