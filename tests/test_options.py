"""Design options in typed groups, resolved once (ofmpc_gen.design.options / settings)."""
from dataclasses import fields

import pytest

from ofmpc_gen.design.options import (GROUPS, OPTION_ORDER, ConstraintOptions, DesignOptions,
                                      EstimationOptions, WeightOptions, option_fields)
from ofmpc_gen.design.plants import get_plant
from ofmpc_gen.design.settings import ResolvedOptions, resolve
from ofmpc_gen.errors import DesignError


def test_every_option_is_in_one_group_and_in_the_order_once():
    own = [f.name for f in fields(DesignOptions) if f.name not in GROUPS]
    grouped = [f.name for cls in GROUPS.values() for f in fields(cls)]
    assert sorted(own + grouped) == sorted(OPTION_ORDER)
    assert len(set(OPTION_ORDER)) == len(OPTION_ORDER) == len(own) + len(grouped)
    assert [f.name for f in option_fields()] == list(OPTION_ORDER)


def test_options_by_name_go_to_their_group_and_back_in_order():
    o = DesignOptions.of(Ts=1e-4, alpha=[0.2, 0.3], du_max=0.5, rho=2.0, region_x=[1, 2],
                         name="x")
    assert isinstance(o.weights, WeightOptions) and o.weights.alpha == (0.2, 0.3)
    assert isinstance(o.constraints, ConstraintOptions) and o.constraints.du_max == 0.5
    assert isinstance(o.estimation, EstimationOptions) and o.estimation.rho == 2.0
    assert o.certification.region_x == (1, 2) and o.value("region_x") == (1, 2)
    data = o.to_json_dict()
    assert list(data) == list(OPTION_ORDER) and data["alpha"] == [0.2, 0.3]
    assert DesignOptions.of(**data) == o
    assert o.replace(du_max=0.25).constraints.du_max == 0.25 and o.constraints.du_max == 0.5


@pytest.mark.parametrize("values,key", [({"estimator": "kalman"}, "estimator"),
                                        ({"y_soft": 0.0}, "y_soft"),
                                        ({"precision": "single"}, "precision"),
                                        ({"N": 4, "y_horizon": 5}, "y_horizon"),
                                        ({"alpha": 1.5}, "alpha"),
                                        ({"bogus": 1}, "bogus")])
def test_a_bad_option_is_refused_naming_it_in_any_group(values, key):
    with pytest.raises(DesignError) as e:
        DesignOptions.of(Ts=1e-4, name="x", **values)
    assert e.value.field == key


def test_settings_are_resolved_once_and_read_as_what_was_given(monkeypatch):
    """resolve returns settings that read as the given mapping; resolving them again for
    the same plant (build_design does) is the same object, no second resolution."""
    spec = get_plant("amb_1dof")
    given = {"alpha": 0.3, "plant.m": 2.0}
    ro = resolve(spec, given)
    assert isinstance(ro, ResolvedOptions) and dict(ro) == given
    assert ro.plant_overrides == {"m": 2.0} and ro.options.weights.alpha == 0.3

    def again(**values):
        raise AssertionError("resolved a second time")
    monkeypatch.setattr(DesignOptions, "of", again)
    assert resolve(spec, ro) is ro


def test_a_plant_file_is_loaded_once_per_version(tmp_path):
    """One run's stages share one PlantSpec of a plant file; an edited file is read again."""
    import os
    import shutil
    path = str(tmp_path / "mixer_copy.py")
    shutil.copy(os.path.join(os.path.dirname(__file__), "plants", "mixer.py"), path)
    first = get_plant(path)
    assert get_plant(path) is first
    with open(path, "a", encoding="utf-8") as fh:
        fh.write("\n# edited\n")
    again = get_plant(path)
    assert again is not first and again.name == first.name
    assert get_plant(path) is again
