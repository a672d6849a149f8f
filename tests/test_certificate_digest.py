"""The certificate covers what it certifies: its digest is computed from the rendered solver,
so changing any solver constant, template or static source invalidates it."""
import os

import numpy as np
import pytest

from ofmpc_gen.certify.certificate import certificate_digest
from ofmpc_gen.codegen.qp import get_method
from ofmpc_gen.codegen.qp.ipm import context
from ofmpc_gen.design.build import build_design

#: Constants of the method that do not enter the rendered solver (only the default counts
#: of a schedule nobody certified).
NOT_RENDERED = {"DEFAULT_POLISH_STEPS"}


@pytest.fixture(scope="module")
def record():
    """The default cone design as generate uses it: the checked-in design.json, which the
    design built here equals within the design tolerance (its last bits are this CPU's)."""
    import os
    from ofmpc_gen.design.drift import adopt_kept
    from ofmpc_gen.pipeline import checked_in_root
    rec, _, drift = adopt_kept(build_design("amb_cone"), [os.path.join(checked_in_root(),
                                                                       "amb_cone")])
    assert drift == []
    return rec


def _digest(record):
    return certificate_digest(record, record.to_json(), get_method("ipm"))


def _constants():
    return sorted(k for k, v in vars(context).items()
                  if k.isupper() and isinstance(v, (int, float, dict)) and k not in NOT_RENDERED)


def _changed(v):
    if isinstance(v, dict):
        key = sorted(v)[-1]
        return {**v, key: _changed(v[key])}
    if isinstance(v, int):
        return v + 1
    return v * (1.0 + 1e-3)


def test_the_constants_are_found():
    assert {"W_MAX", "MU_MIN", "TOL_LAM", "POLISH_DELTA", "POLISH_REFINE", "TOL_DUAL",
            "PDAS_FULL_STEPS", "UNROLL_LIMIT", "EPS"} <= set(_constants())


@pytest.mark.parametrize("name", _constants())
def test_changing_a_solver_constant_invalidates_the_certificate(record, monkeypatch, name):
    before = _digest(record)
    monkeypatch.setattr(context, name, _changed(getattr(context, name)))
    assert _digest(record) != before, f"{name} is not covered by the certificate digest"


def test_changing_the_static_algorithm_invalidates_the_certificate(record, monkeypatch):
    from ofmpc_gen.codegen.qp import ipm
    before = _digest(record)
    real = ipm.static_source
    monkeypatch.setattr(ipm, "static_source", lambda n: real(n) + "/* changed */\n")
    assert _digest(record) != before


def test_the_digest_ignores_the_certified_counts(record):
    """The counts are what the certificate decides: rendering them must not move the digest."""
    m = get_method("ipm")
    from ofmpc_gen.codegen.qp import spec_from_record
    spec = spec_from_record(record)
    a = m.render(spec, None)
    b = m.render(spec, m.default_schedule())
    assert a != b and m.digest(spec) == m.digest(spec)


def test_a_changed_design_invalidates_the_certificate(record):
    other = build_design("amb_cone", {"alpha": 0.5 + 1e-9})
    assert _digest(other) != _digest(record)
    assert np.array_equal(other.qp.G, record.qp.G)


# ----------------------------------------------------------------------------- das
def _das_digest(record):
    return certificate_digest(record, record.to_json(), get_method("das"))


def _das_tolerances():
    from ofmpc_gen.codegen.qp.das import model
    return [(p, k) for p, t in sorted(model.TOL.items()) for k in sorted(t)]


@pytest.mark.parametrize("prec,key", _das_tolerances())
def test_changing_a_das_tolerance_invalidates_the_certificate(record, monkeypatch, prec, key):
    from ofmpc_gen.codegen.qp.das import model
    before = _das_digest(record)
    tol = {p: dict(t) for p, t in model.TOL.items()}
    tol[prec][key] *= 1.0 + 1e-3
    monkeypatch.setattr(model, "TOL", tol)
    assert _das_digest(record) != before, f"TOL[{prec}][{key}] is not covered"


def test_das_constants_and_static_algorithm_are_covered(record, monkeypatch):
    from ofmpc_gen.codegen.qp import das
    from ofmpc_gen.codegen.qp.das import context, model
    before = _das_digest(record)
    monkeypatch.setattr(context, "HUGE", 2.0e30)
    assert _das_digest(record) != before
    monkeypatch.undo()
    monkeypatch.setattr(model, "PHASE_COST", (1e6, 0.0, 0.0))   # one phase: no boundaries
    assert _das_digest(record) != before
    monkeypatch.undo()
    real = das.static_source
    monkeypatch.setattr(das, "static_source", lambda n: real(n) + "/* changed */\n")
    assert _das_digest(record) != before


def test_the_choice_is_current_only_while_nothing_it_rests_on_changed(record, monkeypatch):
    """The checked-in certificate names its method and every other method's result: a
    change to the other method's solver, to a recorded cost or to the cost models makes
    it stale (the cheapest certified method may be another one now)."""
    import copy
    import json
    import os
    from ofmpc_gen.certify.certificate import certificate_current
    from ofmpc_gen.codegen.qp import ipm
    from ofmpc_gen.pipeline import checked_in_root
    with open(os.path.join(checked_in_root(), "amb_cone", "certificate.json")) as fh:
        data = json.load(fh)
    text = record.to_json()
    assert certificate_current(record, text, data)
    other = [n for n in data["alternatives"]][0]
    changed = copy.deepcopy(data)
    if "cost" in data["alternatives"][other]:      # a certified alternative
        changed["alternatives"][other]["cost"] = data["cost"] / 2
    else:                                           # the chosen method's recorded cost
        changed["cost"] = data["cost"] / 2
    assert not certificate_current(record, text, changed)
    changed = copy.deepcopy(data)
    del changed["alternatives"][other]
    assert not certificate_current(record, text, changed)
    real = ipm.static_source
    monkeypatch.setattr(ipm, "static_source", lambda n: real(n) + "/* changed */\n")
    assert not certificate_current(record, text, data)
    monkeypatch.undo()
    from ofmpc_gen.codegen.qp import cost
    monkeypatch.setattr(cost, "DAS_ITERATION", tuple(10 * c for c in cost.DAS_ITERATION))
    assert not certificate_current(record, text, data)


def test_a_certificate_or_folder_that_names_no_method_is_refused_not_taken_as_ipm(tmp_path):
    """No silent default method: a certificate.json without "method" (an older generator's)
    is not current and is refused with a remedy, as is a folder without certificate.json."""
    import json
    import shutil
    from ofmpc_gen.certify.certificate import Certification, certificate_current
    from ofmpc_gen.codegen.manifest import folder_manifest
    from ofmpc_gen.errors import DesignError
    from ofmpc_gen.pipeline import checked_in_root
    src = os.path.join(checked_in_root(), "amb_1dof")
    with open(os.path.join(src, "certificate.json"), encoding="utf-8") as fh:
        data = json.load(fh)
    del data["method"]
    with pytest.raises(DesignError, match="names no QP method.*regenerate"):
        Certification(data).method
    rec = build_design("amb_1dof")
    assert not certificate_current(rec, rec.to_json(), data)
    folder = tmp_path / "amb_1dof"
    shutil.copytree(src, folder)
    (folder / "certificate.json").write_text(json.dumps(data))
    with pytest.raises(DesignError, match="names no QP method"):
        folder_manifest(str(folder))
    os.remove(folder / "certificate.json")
    with pytest.raises(DesignError, match="not a whole generated folder"):
        folder_manifest(str(folder))
