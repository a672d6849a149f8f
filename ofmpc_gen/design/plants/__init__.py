"""Plant registry.

Built-in plants are ``amb_1dof``, ``amb_cone`` and ``amb_flywheel`` (a gyroscopic rim rotor
on the cone's bearings).  A user plant is a Python
module that defines ``SPEC = PlantSpec(...)`` (see ``docs/plants.md``); it is
used either by registering it::

    from ofmpc_gen.design.plants import register
    register(my_module.SPEC)

or, from the command line, by passing its path instead of a name
(``python cli.py design path/to/my_plant.py``) or a ``module:ATTR`` reference.  A linear
plant can also be a file of matrices (``plant.npz``, ``.json``, ``.mat``:
:mod:`.linear_file`).
"""
from __future__ import annotations

import importlib
import importlib.util
import os
from typing import Dict

from ...errors import DesignError
from . import amb_1dof
from . import amb_cone
from . import amb_flywheel
from .base import CoilMap, Param, PlantModel, PlantSpec, positive_param
from .linear_file import SUFFIXES, load_linear_plant

__all__ = ["CoilMap", "Param", "PlantModel", "PlantSpec", "positive_param",
           "register", "get_plant", "builtin_names"]

_REGISTRY: Dict[str, PlantSpec] = {}


def register(spec: PlantSpec, *, replace: bool = False) -> PlantSpec:
    """Make ``spec`` available by ``spec.name``."""
    if not isinstance(spec, PlantSpec):
        raise DesignError("plant", f"register() needs a PlantSpec, got {type(spec).__name__}")
    if spec.name in _REGISTRY and not replace and _REGISTRY[spec.name] is not spec:
        raise DesignError("plant", f"a plant named {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec
    return spec


def builtin_names():
    """Names of the registered plants, sorted."""
    return sorted(_REGISTRY)


def _load_module_file(path: str):
    name = "ofmpc_user_plant_" + os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise DesignError("plant", f"cannot import {path!r} as a Python module")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # the user's module failed: say so in one line
        raise DesignError("plant", f"importing {path!r} failed: {type(exc).__name__}: {exc}") from None
    return module


def get_plant(ref: str) -> PlantSpec:
    """Return a plant by registry name, ``.py`` path, ``module:ATTR`` or the path of a linear
    plant file (``.npz``, ``.json``, ``.mat``: :mod:`.linear_file`)."""
    if ref in _REGISTRY:
        return _REGISTRY[ref]
    if ref.lower().endswith(SUFFIXES) or ref.endswith(".py"):
        return _file_plant(ref)
    if ":" in ref:
        mod_name, attr = ref.split(":", 1)
        try:
            obj = getattr(importlib.import_module(mod_name), attr, None)
        except ImportError as exc:
            raise DesignError("plant", f"cannot import module {mod_name!r}: {exc}") from None
    else:
        raise DesignError("plant", f"unknown plant {ref!r}; built-in: {', '.join(builtin_names())} "
                                   "(or give a path to a .py file defining SPEC, or a linear plant "
                                   "file .npz / .json / .mat)")
    if not isinstance(obj, PlantSpec):
        raise DesignError("plant", f"{ref!r} does not define a PlantSpec named SPEC")
    return obj


#: Plants loaded from files, by (absolute path, modification time, size): one load per
#: version of the file, so that one run's stages share one PlantSpec.
_FILE_PLANTS: dict = {}


def _file_plant(ref: str) -> PlantSpec:
    """The plant of a ``.py`` file defining ``SPEC`` or of a linear plant file."""
    try:
        st = os.stat(ref)
    except OSError:
        raise DesignError("plant", f"no such file {ref!r}") from None
    key = (os.path.abspath(ref), st.st_mtime_ns, st.st_size)
    if key not in _FILE_PLANTS:
        if ref.lower().endswith(SUFFIXES):
            obj = load_linear_plant(ref)
        else:
            obj = getattr(_load_module_file(ref), "SPEC", None)
            if not isinstance(obj, PlantSpec):
                raise DesignError("plant", f"{ref!r} does not define a PlantSpec named SPEC")
        _FILE_PLANTS[key] = obj
    return _FILE_PLANTS[key]


register(amb_1dof.SPEC)
register(amb_cone.SPEC)
register(amb_flywheel.SPEC)
