"""The command after NOT_CONVERGED (ofmpc_gen/codegen/fallback.py): defined, feasible,
never costlier than the solver's last iterate, and the C does what the Python states.

The checked-in amb_cone controller is rebuilt with its das solver cut to one iteration
(-DAMB_CONE_QP_ITERATIONS=1), so that periods with constraint-active QPs end NOT_CONVERGED;
the Python side runs the same das C at the same count (certify.das_run) and applies
:func:`fallback_plan`.
"""
import os
import shutil

import numpy as np
import pytest

from ofmpc_gen.certify.das_run import DasRun
from ofmpc_gen.codegen.fallback import fallback_plan
from ofmpc_gen.codegen.qp import spec_from_record
from ofmpc_gen.design.record import load_record
from ofmpc_gen.design.reference import QPSolution, ReferenceController
from ofmpc_gen.pipeline import checked_in_root


def _cost(spec, g, z):
    return 0.5 * z @ spec.H @ z + g @ z


def _feasible(spec, z, tol=1e-12):
    return bool(np.all(spec.G() @ z <= spec.h() + tol))


class _CutDas:
    """The das solver at K iterations with the step's fallback: what the C step does."""

    def __init__(self, spec, k):
        self.spec, self.das = spec, DasRun(spec, "double", k)
        self.flagged = self.replaced = 0

    def solve(self, g, h):
        r = self.das.solve(g[None, :])
        z, st = r.z[0], int(r.status[0])
        if st != 0:
            self.flagged += 1
            zf = fallback_plan(self.spec, g, z)
            self.replaced += int(not np.array_equal(zf, z))
            z = zf
        return QPSolution(z=z, status=str(st), polished=True)


def test_fallback_is_feasible_and_no_costlier():
    rec = load_record(os.path.join(checked_in_root(), "amb_cone"))
    spec = spec_from_record(rec)
    rng = np.random.default_rng(3)
    das = DasRun(spec, "double", 1)
    picked = 0
    for _ in range(200):
        g = rng.normal(size=spec.nv) * 30.0
        z = das.solve(g[None, :]).z[0]
        zf = fallback_plan(spec, g, z)
        assert _feasible(spec, zf)
        assert _cost(spec, g, zf) <= _cost(spec, g, z) + 1e-12
        picked += int(not np.array_equal(zf, z))
    assert 0 < picked < 200   # both candidates win somewhere: the comparison matters


@pytest.mark.parametrize("precision", ["double"])
def test_c_step_applies_the_fallback(tmp_path, precision):
    from ofmpc_gen.toolchain.binding import CController
    from ofmpc_gen.toolchain.build import build_controller
    src = os.path.join(checked_in_root(), "amb_cone")
    out = str(tmp_path / "amb_cone")
    shutil.copytree(src, out, ignore=shutil.ignore_patterns("build"))
    build_controller(out, precision, extra_defines=["AMB_CONE_QP_ITERATIONS=1"],
                     example=False)
    rec = load_record(out)
    spec = spec_from_record(rec)
    c = CController(out, precision)
    cut = _CutDas(spec, 1)
    py = ReferenceController(rec, qp_solver=cut)
    scale = np.asarray(rec.y_range, float) * np.ones(rec.model.ny)
    rng = np.random.default_rng(5)
    lim = spec.Ku
    for k in range(60):   # a rotor resting off centre, then noise around it
        y = rec.info.y0 - 0.4 * scale * np.exp(-k / 20.0) + 0.01 * scale * rng.normal(size=scale.size)
        uc, _ = c.step(y)
        up, _ = py.step(y)
        assert np.allclose(uc, up, rtol=0, atol=1e-9), (k, uc - up)
        du = uc - rec.info.u0
        assert np.all(lim @ du <= spec.b_up + 1e-12)
        assert np.all(-lim @ du <= spec.b_lo + 1e-12)
    flagged = sum(1 for s in c.statuses if s & 1)
    assert flagged == cut.flagged and flagged > 0
    assert cut.replaced > 0   # the fallback changed the command in some flagged period
