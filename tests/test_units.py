"""Unit-free rank and detectability verdicts: the same plant with its disturbances in N or in
kN (or with any other scaling of a disturbance channel) gets the same verdict and the same
controller; a disturbance model that cannot work is refused in every unit."""
import numpy as np
import pytest

from ofmpc_gen.design.augment import equilibrated, numerical_rank
from ofmpc_gen.design.build import build_design
from ofmpc_gen.errors import DesignError


@pytest.fixture(scope="module")
def cone():
    return build_design("amb_cone")


@pytest.mark.parametrize("scale", [1e-6, 1e-4, 1e-3, 1e3, 1e6])
def test_a_disturbance_in_other_units_gets_the_same_verdict_and_regulator(cone, scale):
    """Bd x scale is the disturbance in units 1/scale as large (1e-3: forces in kN): it is
    accepted (it was refused as undetectable below 1e-3), with the same regulator.  The
    estimator's default noise variances (var_wd) are per disturbance unit, so its gain
    follows the unit; that is not yet unit-free."""
    d = build_design("amb_cone", {"Bd": (cone.model.Bd * scale).tolist()})
    assert d.closed_loop_radius == pytest.approx(cone.closed_loop_radius, rel=1e-12)
    assert np.allclose(d.K, cone.K, rtol=0, atol=1e-9 * np.abs(cone.K).max())
    assert d.est.spectral_radius < 1.0


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_a_disturbance_model_that_cannot_work_is_refused_in_every_unit(cone, scale):
    Bd = np.array(cone.model.Bd)
    Bd[:, 1] = Bd[:, 0]                       # two channels the outputs cannot tell apart
    with pytest.raises(DesignError) as exc:
        build_design("amb_cone", {"Bd": (Bd * scale).tolist()})
    assert exc.value.field == "Bd"


def test_the_rank_does_not_depend_on_row_and_column_units():
    rng = np.random.default_rng(2)
    M = rng.standard_normal((6, 4)) @ np.diag([1.0, 1.0, 1.0, 0.0]) @ rng.standard_normal((4, 4))
    for dr, dc in ((1e-8, 1e6), (1e5, 1e-7)):
        R = np.diag(np.logspace(0, np.log10(dr), 6))
        C = np.diag(np.logspace(0, np.log10(dc), 4))
        assert numerical_rank(R @ M @ C) == numerical_rank(M) == 3
    E = equilibrated(M * 1e-9)
    assert np.max(np.abs(E)) == pytest.approx(1.0, rel=1e-2)
