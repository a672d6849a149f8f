"""The old path of the plant classes: ``ofmpc_gen.plants`` is ``ofmpc_gen.design.plants``.

Plant modules written against the old docs (``from ofmpc_gen.plants.base import
PlantSpec``) keep working, with a DeprecationWarning that names the new path; new code
imports ``from ofmpc_gen import PlantSpec`` (or ``ofmpc_gen.design.plants``).
"""
import importlib
import pkgutil
import sys
import warnings

from .design import plants as _new

warnings.warn("ofmpc_gen.plants moved: import from ofmpc_gen (PlantSpec, CoilMap, PlantModel, "
              "positive_param) or ofmpc_gen.design.plants", DeprecationWarning, stacklevel=2)

for _m in pkgutil.iter_modules(_new.__path__):
    sys.modules[f"{__name__}.{_m.name}"] = importlib.import_module(f"{_new.__name__}.{_m.name}")

__path__ = []          # a package, so that ofmpc_gen.plants.<module> resolves (to the aliases)


def __getattr__(name):
    return getattr(_new, name)
