"""What generate --check compares does not depend on the machine.

The design stage runs on numpy's BLAS / LAPACK, whose kernels (picked per CPU, or by
OPENBLAS_CORETYPE) round differently in the last bits.  So:

- a regenerated design counts as current while every matrix is within
  ``DESIGN_RTOL`` of the checked-in design.json (shown here by perturbing every number of
  the checked-in designs by a few ulps, which is what another kernel does);
- everything rendered from a design.json (the C, the certificate's digests) is a function
  of that text alone: :mod:`ofmpc_gen.fixedla` does the render-time arithmetic with
  correctly rounded sums (shown here by rendering in a child process that runs another
  OpenBLAS kernel, and by the order independence of the sums).

The tests leave this process's OPENBLAS_* variables as the machine has them.
"""
import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from ofmpc_gen import fixedla
from ofmpc_gen.design.drift import DESIGN_RTOL, adopt_kept, design_drift
from ofmpc_gen.design.record import DesignRecord

GEN = os.path.join(ROOT, "generated")


def _perturbed(text: str, ulps: int, seed: int) -> str:
    """design.json with every float of its computed entries moved by up to ``ulps`` ulps
    (the settings, which are inputs, kept)."""
    rng = np.random.default_rng(seed)
    data = json.loads(text)

    def walk(v):
        if isinstance(v, float) and v != 0.0 and np.isfinite(v):
            k = int(rng.integers(-ulps, ulps + 1))
            return float(v + k * np.spacing(v))
        if isinstance(v, list):
            return [walk(x) for x in v]
        if isinstance(v, dict):
            return {k: walk(x) for k, x in v.items()}
        return v
    keep = {"options", "overrides", "params", "Ts"}
    out = {k: (v if k in keep else walk(v)) for k, v in data.items()}
    return json.dumps(out, sort_keys=True, indent=1, allow_nan=False) + "\n"


@pytest.mark.parametrize("name", ["amb_1dof", "amb_cone"])
def test_a_design_a_few_ulps_off_is_the_checked_in_design(name):
    with open(os.path.join(GEN, name, "design.json"), encoding="utf-8") as fh:
        kept = fh.read()
    moved = _perturbed(kept, 4, seed=1)
    assert moved != kept
    assert design_drift(moved, kept) == []
    fresh = DesignRecord.from_json(moved)
    record, text, drift = adopt_kept(fresh, [os.path.join(GEN, name)])
    assert text == kept and drift == [] and record.to_json() == kept


def test_a_changed_setting_or_a_moved_matrix_is_named():
    with open(os.path.join(GEN, "amb_1dof", "design.json"), encoding="utf-8") as fh:
        kept = fh.read()
    data = json.loads(kept)
    data["H"][0][0] *= 1.0 + 100 * DESIGN_RTOL
    drift = design_drift(json.dumps(data), kept)
    assert [d.key for d in drift] == ["H"] and 50 * DESIGN_RTOL < drift[0].change < 200 * DESIGN_RTOL
    data = json.loads(kept)
    data["options"]["cert_offset"] = float(np.nextafter(data["options"]["cert_offset"], 1.0))
    assert [d.key for d in design_drift(json.dumps(data), kept)] == ["options"]


def test_check_passes_when_the_design_stage_rounds_differently(monkeypatch):
    """generate --all --check with every design built a few ulps off the checked-in one
    (as on a machine with another BLAS kernel): current, certificates reused."""
    import ofmpc_gen.pipeline as pipeline
    real = pipeline.build_design

    def off_by_ulps(plant, sets):
        rec = real(plant, sets)
        return DesignRecord.from_json(_perturbed(rec.to_json(), 3, seed=7))
    monkeypatch.setattr(pipeline, "build_design", off_by_ulps)
    assert pipeline.check(GEN) == []


# --- the render stage: a function of design.json alone ---------------------------------

_RENDER = r"""
import json, sys
from ofmpc_gen.certify.certificate import Certification, certificate_digest, fixed_schedule
from ofmpc_gen.codegen.qp import methods, spec_from_record
from ofmpc_gen.design.record import DesignRecord
from ofmpc_gen.pipeline import render_all
out = {}
for path in sys.argv[1:]:
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    rec = DesignRecord.from_json(text)
    files = render_all(rec, fixed_schedule(rec, 9, method="das"))
    files["digests"] = " ".join(certificate_digest(rec, text, m) for m in methods().values())
    out[path] = files
json.dump(out, sys.stdout, sort_keys=True)
"""

#: Designs whose rendering takes every render-time computation: the das and ipm
#: solvers (their digests), the fallback, rate rows, output rows, the reduced observer,
#: the delta-u form, the constrained target selector, unbalance rejection.
VARIANTS = [("amb_1dof", {}), ("amb_cone", {}),
            ("amb_1dof", {"du_max": 0.5, "observer": "reduced"}),
            ("amb_1dof", {"formulation": "delta_u", "M": 3}),
            ("amb_1dof", {"y_min": -2e-4, "y_max": 2e-4, "y_horizon": 4, "M": 3}),
            ("amb_1dof", {"target": "constrained"}), ("amb_cone", {"target": "constrained"}),
            ("amb_flywheel", {"unbalance": True, "omega": 2000.0})]


def _render_in_child(paths, coretype=None) -> dict:
    env = dict(os.environ)
    if coretype is not None:
        env["OPENBLAS_CORETYPE"] = coretype
    res = subprocess.run([sys.executable, "-c", _RENDER, *paths], capture_output=True,
                         text=True, env=env, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout)


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"),
                    reason="OpenBLAS kernel names are the x86-64 ones")
def test_the_rendered_folder_is_the_same_under_another_blas_kernel(tmp_path):
    """The same design.json texts rendered with the machine's kernel and with Prescott
    (plain SSE3, no FMA: it rounds unlike every newer kernel, and runs on every x86-64
    CPU): every file and every method's certificate digest byte for byte equal."""
    from ofmpc_gen.design.build import build_design
    paths = []
    for i, (plant, sets) in enumerate(VARIANTS):
        p = tmp_path / f"d{i}.json"
        p.write_text(build_design(plant, {**sets, "name": f"v{i}"}).to_json())
        paths.append(str(p))
    here = _render_in_child(paths)
    other = _render_in_child(paths, "Prescott")
    for p in paths:
        diff = sorted(f for f in here[p] if here[p][f] != other[p].get(f))
        assert diff == [], f"{p}: {diff} depend on the BLAS kernel"


def test_fixedla_sums_do_not_depend_on_the_order_of_their_terms():
    """A permutation of the inner dimension (what another kernel's blocking does) gives the
    same bits: each entry is the correctly rounded sum of the rounded products."""
    rng = np.random.default_rng(3)
    a, b = rng.standard_normal((7, 40)) * 1e3, rng.standard_normal((40, 5))
    perm = rng.permutation(40)
    assert np.array_equal(fixedla.matmul(a, b), fixedla.matmul(a[:, perm], b[perm]))
    assert fixedla.dot(a[0], b[:, 0]) == fixedla.dot(a[0, perm], b[perm, 0])
    assert np.array_equal(fixedla.row_norms(a), fixedla.row_norms(a[:, perm]))


def test_fixedla_is_as_accurate_as_lapack():
    rng = np.random.default_rng(4)
    for n in (1, 3, 12, 40):
        x = rng.standard_normal((n, n))
        a = x @ x.T + n * np.eye(n)
        na = np.linalg.norm(a, 2)
        L = fixedla.cholesky(a)
        assert np.allclose(L @ L.T, a, rtol=0, atol=1e-13 * na)
        assert np.allclose(fixedla.spd_inverse(a) @ a, np.eye(n), rtol=0, atol=1e-12)
        ev = np.linalg.eigvalsh(a)
        assert np.allclose(fixedla.eigvalsh(a), ev, rtol=0, atol=1e-13 * ev[-1])
        assert fixedla.spd_condition(a) == pytest.approx(ev[-1] / ev[0], rel=1e-10)
        b = rng.standard_normal((n, 2))
        assert np.allclose(a @ fixedla.spd_solve(a, b), b, rtol=0, atol=1e-12 * na)
    with pytest.raises(np.linalg.LinAlgError):
        fixedla.cholesky(np.array([[1.0, 2.0], [2.0, 1.0]]))
