"""ofmpc_gen: offset-free MPC design and embedded C generation for magnetic bearings.

The public API (docs/python-api.md), imported on first use so that ``import ofmpc_gen``
stays fast::

    import ofmpc_gen as og
    rec = og.design("amb_cone", M=3)            # DesignRecord
    ctl = og.generate(rec, "out/cone_m3")      # write, certify, build -> Controller
    u, status = ctl.step(y, r)

Names: :func:`design`, :func:`generate`, :func:`load`, :class:`Controller`,
:class:`DesignRecord`, :class:`DesignError`, and the plant classes :class:`PlantSpec`,
:class:`CoilMap`, :class:`PlantModel`, :func:`positive_param`.
"""
from . import design as _design_stage   # noqa: F401  (first, so that the name below wins)
from .version import __version__

#: public name -> module that defines it
_EXPORTS = {
    "generate": "ofmpc_gen.api", "load": "ofmpc_gen.api", "Controller": "ofmpc_gen.api",
    "DesignRecord": "ofmpc_gen.design.record", "DesignError": "ofmpc_gen.errors",
    "PlantSpec": "ofmpc_gen.design.plants.base", "CoilMap": "ofmpc_gen.design.plants.base",
    "PlantModel": "ofmpc_gen.design.plants.base",
    "positive_param": "ofmpc_gen.design.plants.base",
}

__all__ = ["__version__", "design", *_EXPORTS]


def design(plant, **options):
    """The design of ``plant`` with plant parameters and design options as keyword
    arguments: :func:`ofmpc_gen.api.design` (``ofmpc_gen.design`` the sub-package is
    imported above, so that this name, not the package, is ``og.design``)."""
    from .api import design as _design
    return _design(plant, **options)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ofmpc_gen' has no attribute {name!r}")


def __dir__():
    return sorted(set(__all__))
