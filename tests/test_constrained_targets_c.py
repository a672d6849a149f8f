"""target=constrained in C (issue 13): the target QP is a second certified das solver.

The selector of :class:`ofmpc_gen.design.targets.TargetQp` (exact targets when inside the
limits, else the QP in ut) is generated as ``<name>_tq_qp.c``, certified in
certificate.json ``"targets"`` and verified QP by QP and in a run whose references the
heaters of a two-zone thermal plant cannot hold (``saturation_run``).
"""
import json
import os

import numpy as np
import pytest

from conftest import DC_MOTOR, MAGLEV, SERVO, THERMAL
from ofmpc_gen.certify.targets import saturation_reference, targets_current
from ofmpc_gen.codegen.controller import check_generatable
from ofmpc_gen.design import build_design
from ofmpc_gen.design.pid import require_pd
from ofmpc_gen.design.record import load_record
from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.errors import DesignError
from ofmpc_gen.pipeline import generate
from ofmpc_gen.toolchain.binding import CController
from ofmpc_gen.toolchain.build import build_controller


@pytest.fixture(scope="module")
def thermal(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("ct") / "thermal2")
    _, cert = generate(THERMAL, {}, out)
    return out, load_record(out), cert


def test_target_qp_is_certified_and_listed_in_the_folder(thermal):
    out, record, cert = thermal
    t = cert.data["targets"]
    assert t["method"] == "das" and t["active_fraction"] > 0.1
    for p in ("double", "float"):
        assert t[p]["max_du0"] <= t[p]["tol_du0"]
        assert t[p]["validation"]["failures"] == 0
    for f in ("thermal2_tq_qp.c", "thermal2_tq_qp.h", "thermal2_tq_qp_das.inc",
              "thermal2_tq_config.h"):
        assert os.path.isfile(os.path.join(out, f)), f
    assert targets_current(record, cert.data)
    # its heaters (8 W from u0) in the QP's units of 8: the target QP's answer scaled back
    c = open(os.path.join(out, "thermal2.c")).read()
    assert "uc[0] *= LIT(8.0);" in c and "uc[1] *= LIT(8.0);" in c
    stale = json.loads(json.dumps(cert.data))
    stale["targets"]["solver_digest"] = "0" * 64
    assert not targets_current(record, stale)
    assert not targets_current(record, {k: v for k, v in cert.data.items() if k != "targets"})


def test_verify_checks_the_target_qp_and_a_saturating_run(thermal):
    from ofmpc_gen.certify.verify import verify
    out, _, _ = thermal
    rep = verify(out, n=1000)
    assert rep["ok"], rep
    sr = rep["targets"]["saturation_run"]
    assert sr["periods_saturated"] > 100 and sr["max_du"] <= 1e-9 and not sr["stopped"]
    assert sr["replay_max_du"] <= 1e-9 and sr["held"] and sr["limit_margin"] <= 1e-9


def test_a_design_that_loses_its_saturation_run_is_reported_not_failed(tmp_path):
    """maglev with constrained targets drops the ball under full-range references in Python
    as in C; verify passes on the replay (the C matches) and says the design did not hold."""
    from ofmpc_gen.certify.verify import verify
    out = str(tmp_path / "maglev")
    generate(MAGLEV, {"target": "constrained"}, out)
    rep = verify(out, n=500)
    sr = rep["targets"]["saturation_run"]
    assert sr["stopped"] and sr["stopped_c"] and not sr["held"]
    assert sr["replay_max_du"] <= 1e-9 and sr["max_dx"] <= 1e-9 and sr["ok"] and rep["ok"]


def test_compiled_targets_stay_inside_the_limits_and_match_python(thermal):
    out, record, _ = thermal
    build_controller(out, "double", example=False)
    c, ref = CController(out), ReferenceController(record)
    r_of = saturation_reference(record)
    r0 = record.targets.Hsel @ record.info.y0
    y = record.info.y0.copy()
    m = record.model
    x = np.zeros(m.nx)
    Gu, hu = record.limits.rows
    outside = 0
    for k in range(300):
        r = r0 + r_of(k * record.Ts)
        uc, ic = c.step(y, r)
        up, ip = ref.step(y, r)
        assert np.max(np.abs(uc - up)) <= 1e-9
        assert np.all(Gu @ ic.ut <= hu + 1e-9)              # the target never asks too much
        np.testing.assert_allclose(ic.ut, ip.ut, atol=1e-9)
        np.testing.assert_allclose(ic.xt, ip.xt, atol=1e-9)
        outside += not record.target_qp.inside(record.targets(ip.dhat, r - r0)[1])
        x = m.A @ x + m.B @ (uc - record.info.u0)          # the linear plant, deviations
        y = record.info.y0 + m.C @ x
    assert outside > 50


@pytest.mark.parametrize("plant", [SERVO, DC_MOTOR])
def test_a_plant_with_an_integrator_is_refused_at_design_time(plant):
    with pytest.raises(DesignError) as exc:
        build_design(plant, {"target": "constrained"})
    assert exc.value.field == "target" and "integrator" in str(exc.value)


def test_the_pid_read_off_refuses_constrained_targets():
    d = build_design("amb_cone", {"target": "constrained"})
    check_generatable(d)                                    # the MPC generates
    with pytest.raises(DesignError) as exc:
        require_pd(d)
    assert exc.value.field == "target"
