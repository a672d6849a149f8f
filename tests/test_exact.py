"""Exact complexity certification of the das solver (ofmpc_gen.certify.exact): the proven
count bounds every parameter of the region, the pieces' sample points re-run exactly as the
pieces say, and certificate.json / the header say whether the count is proven."""
import json
import os

import numpy as np
import pytest

from conftest import ROOT
from ofmpc_gen.certify.das_run import DasRun
from ofmpc_gen.certify.exact_cert import (_job, applies, apply_exact, check_samples,
                                          exact_text)
from ofmpc_gen.codegen.qp import spec_from_record
from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.record import load_record
from ofmpc_gen.design.region import default_region, gradient_map

GEN = os.path.join(ROOT, "generated")


@pytest.fixture(scope="module")
def small():
    """amb_1dof with M = 6: 6 box rows over a 4-dimensional region, a few hundred pieces."""
    return build_design("amb_1dof", {"M": 6})


@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_proven_count_bounds_every_parameter_of_the_region(small, precision):
    res = _job(precision, small.to_json(), 120.0)
    assert res["proven"] and res["pieces"] > 50
    k = res["iterations"]
    spec = spec_from_record(small)
    Gt, _ = gradient_map(small)
    half = default_region(small).half_widths
    rng = np.random.default_rng(11)
    theta = rng.uniform(-1.0, 1.0, (6000, half.size)) * half
    theta[:64] = np.sign(rng.standard_normal((64, half.size))) * half       # vertices
    work = DasRun(spec, precision, 3 * k).solve(theta @ Gt.T).work
    assert work.max() <= k
    assert work.max() == k          # and it is reached: the bound is tight here
    # the pieces' sample points: the C changes its working set as they say
    pts = np.array([s["theta"] for s in res["samples"]])
    claim = np.array([s["work"] for s in res["samples"]])
    got = DasRun(spec, precision, k).solve(pts @ Gt.T).work
    assert np.array_equal(got, claim) if precision == "double" else np.all(got <= k)


def test_designs_outside_its_scope_are_said_so():
    assert "previous input" in applies(build_design("amb_1dof", {"du_max": 0.5}))
    assert applies(build_design("amb_1dof")) is None


def test_a_proven_count_above_the_sampled_one_is_shipped():
    data = {"input_digest": "x", "double": {"iterations": 10}, "float": {"iterations": 12}}
    exact = {"applies": True, "double": {"proven": True, "iterations": 11, "pieces": 5,
                                         "seconds": 1.0},
             "float": {"proven": False, "why": "time", "pieces": 3, "iterations_reached": 14,
                       "seconds": 1.0}}
    out = apply_exact(data, exact, ["double", "float"])
    assert out["double"] == {"iterations": 11, "sampled_iterations": 10}
    assert out["float"] == {"iterations": 12}            # not proven: the sampled count stays
    text = " ".join(exact_text(out))
    assert "proven worst case 11" in text and "sampled 10" in text and "not a bound" in text


def test_the_checked_in_amb_1dof_count_is_proven_and_the_header_says_so():
    folder = os.path.join(GEN, "amb_1dof")
    with open(os.path.join(folder, "certificate.json"), encoding="utf-8") as fh:
        data = json.load(fh)
    for p in ("double", "float"):
        e = data["exact"][p]
        assert e["proven"] and e["iterations"] == data[p]["iterations"]
    rep = check_samples(load_record(folder), data)
    assert rep and all(r["ok"] and r["agree"] == r["points"] for r in rep.values())
    with open(os.path.join(folder, "amb_1dof.h"), encoding="utf-8") as fh:
        assert "QP iteration count: PROVEN over the region" in fh.read()
    with open(os.path.join(GEN, "amb_cone_m5", "amb_cone_m5.h"), encoding="utf-8") as fh:
        assert "QP iteration count: SAMPLED" in fh.read()


def test_a_split_partition_gives_the_same_proof(small):
    """The region's pieces split into subtrees (tasks of the engine, here run in turn) prove
    the same count over the same number of pieces as one depth-first run."""
    from ofmpc_gen.certify.exact_cert import explore_region
    from ofmpc_gen.workers import use_engine
    with use_engine("serial"):
        one = explore_region(["double"], small.to_json(), 120.0, parts=1)["double"]
        split = explore_region(["double"], small.to_json(), 120.0, parts=4)["double"]
    assert one["proven"] and split["proven"]
    assert (split["iterations"], split["pieces"]) == (one["iterations"], one["pieces"])
    assert len(split["samples"]) == len(one["samples"])


def test_knuths_estimate_of_the_partition_is_of_the_right_size(small):
    """The estimate that tells the cone's partition out of reach is within a small factor
    of a partition that is built (seeded: the same walks on every run)."""
    from ofmpc_gen.certify.exact_cert import estimate_partition
    res = _job("double", small.to_json(), 120.0)
    est = estimate_partition(small.to_json(), "double", probes=300, seed=0)
    assert res["proven"]
    assert res["pieces"] / 4 <= est["mean"] <= 4 * res["pieces"]


def test_an_unfinished_certificate_says_how_far_out_of_reach_it_is(small):
    """The cone's entry: not proven, Knuth's estimate of its partition far above the
    pieces closed, and the text says both; a time-bounded estimate keeps the walks that
    finished in time (none here)."""
    from ofmpc_gen.certify.exact_cert import estimate_partition
    with open(os.path.join(GEN, "amb_cone", "certificate.json"), encoding="utf-8") as fh:
        data = json.load(fh)
    for p in ("double", "float"):
        e = data["exact"][p]
        assert not e["proven"] and e["estimate"]["probes"] >= 20
        assert e["estimate"]["mean"] > 1000 * e["pieces"]
    assert "Knuth's estimate" in " ".join(exact_text(data))
    none = estimate_partition(small.to_json(), "double", probes=400, seconds=0.0)
    assert none["probes"] == 0 and "mean" not in none
