"""The Python API: what ``cli.py design / generate / build`` do, from a script or notebook.

::

    import ofmpc_gen as og
    rec = og.design("amb_1dof", alpha=0.3)            # a DesignRecord (cli.py design)
    ctl = og.generate(rec, "out/amb_1dof")           # write, certify, build: a Controller
    u, status = ctl.step([1e-5])                      # one period of the compiled C
    ctl = og.load("generated/amb_cone")              # an existing folder

Options are keyword arguments, checked exactly as ``--set`` is (a bad one raises
:class:`~ofmpc_gen.errors.DesignError` with the same one-line message);
``og.generate`` writes the same folder, byte for byte, as ``cli.py generate``.
Documented with runnable examples in docs/python-api.md.
"""
from __future__ import annotations

import os
from typing import Any, Optional, Tuple, Union

import numpy as np

from .design.build import build_design
from .design.settings import resolve
from .design.plants import PlantSpec, get_plant
from .design.record import DesignRecord, load_record
from .errors import DesignError

PlantLike = Union[str, PlantSpec]


def _spec(plant: PlantLike) -> PlantSpec:
    if isinstance(plant, PlantSpec):
        return plant
    if not isinstance(plant, str):
        raise DesignError("plant", f"give a plant name, a .py path, 'module:ATTR' or a "
                                   f"PlantSpec, not {type(plant).__name__}")
    return get_plant(plant)


def design(plant: PlantLike, **options: Any) -> DesignRecord:
    """The design of ``plant`` (a registered name, a ``.py`` path defining ``SPEC``,
    ``module:ATTR`` or a :class:`PlantSpec`) with plant parameters and design options
    as keyword arguments (the ``--set`` keys, checked the same way).

    Raises
    ------
    DesignError
        A bad option (naming it and what is allowed) or a design that cannot work.
    """
    return build_design(plant, resolve(_spec(plant), options))


def generate(design_or_plant: Union[DesignRecord, PlantLike], out: str, *,
             method: str = "auto", recertify: bool = False, default_float: bool = False,
             precision: Optional[str] = None, **options: Any) -> "Controller":
    """Write, certify and build the controller folder ``out`` (``cli.py generate`` and
    ``cli.py build``); returns the compiled :class:`Controller` in ``precision`` (default:
    the folder's default precision).

    ``design_or_plant`` is a :class:`DesignRecord` (its plant and settings, updated by
    ``options``) or a plant as for :func:`design`.
    """
    from .codegen.writer import check_out_dir
    from .pipeline import generate as write
    if isinstance(design_or_plant, DesignRecord):
        rec = design_or_plant
        plant: PlantLike = rec.plant_ref
        try:
            _spec(plant)
        except DesignError:
            raise DesignError("plant", f"the design's plant {plant!r} is not a registered name "
                                       "or a path: give the PlantSpec itself to generate()"
                              ) from None
        settings = {**dict(rec.overrides), **options}
    else:
        plant, settings = design_or_plant, dict(options)
    check_out_dir(out)
    write(plant, resolve(_spec(plant), settings), out, recertify=recertify,
          default_float=default_float, method=method)
    return load(out, precision)


def load(folder: str, precision: Optional[str] = None) -> "Controller":
    """The compiled controller of a generated ``folder`` (built first where its build in
    ``precision`` is missing; default precision: the folder's)."""
    return Controller(folder, precision)


class Controller:
    """A generated folder's compiled controller, called through ctypes: the same C that
    goes into the MCU.

    Attributes
    ----------
    folder : str
        The generated folder.
    precision : {"double", "float"}
        The build that is loaded.
    record : DesignRecord
        Its design.json.
    certificate : dict
        Its certificate.json (what is certified, on what region, with what errors).
    """

    def __init__(self, folder: str, precision: Optional[str] = None):
        from .toolchain.binding import CController
        from .toolchain.build import build_controller, folder_precisions
        from .toolchain.fmu import default_precision
        from .certify.certificate import read_certificate
        self.folder = folder
        self.record = load_record(folder)
        name = self.record.name
        self.precision = precision or default_precision(folder, name)
        if self.precision not in folder_precisions(folder):
            raise DesignError("precision", f"{folder!r} is certified in "
                                           f"{' and '.join(folder_precisions(folder))} only")
        if not os.path.isfile(os.path.join(folder, "build", self.precision, f"lib{name}.so")):
            build_controller(folder, self.precision, example=False)
        self.certificate = read_certificate(folder).data
        self.binding = CController(folder, self.precision)

    @property
    def name(self) -> str:
        """The controller's name (the prefix of every C symbol)."""
        return self.record.name

    @property
    def Ts(self) -> float:
        """The control period [s]."""
        return self.record.Ts

    def init(self) -> None:
        """``<name>_init``: estimates and targets to the operating point."""
        self.binding.reset()

    def step(self, y, r=None) -> Tuple[np.ndarray, int]:
        """One period: measurements ``y`` (absolute, output units), references ``r`` of the
        controlled outputs (absolute; None: the operating point) -> (u, status flags)."""
        u, _ = self.binding.step(y, r)
        return u, int(self.binding.statuses[-1])

    @property
    def estimate(self) -> Tuple[np.ndarray, np.ndarray]:
        """(xhat, dhat): the estimate the next step starts from (deviations)."""
        xa = self.binding.estimate()
        return xa[:self.binding.nx].astype(float), xa[self.binding.nx:].astype(float)

    @property
    def targets(self) -> Tuple[np.ndarray, np.ndarray]:
        """(xt, ut): the last step's targets (deviations)."""
        xt, ut = self.binding.targets()
        return xt.astype(float), ut.astype(float)

    def qp(self, g) -> Tuple[np.ndarray, int]:
        """``<name>_qp_solve`` for the linear term ``g`` -> (z, QP status)."""
        import ctypes
        from .codegen.abi import symbol
        b = self.binding
        fn = getattr(b.lib, symbol(self.name, "qp_solve", self.precision))
        ptr = np.ctypeslib.ndpointer(dtype=b.dtype, flags="C_CONTIGUOUS")
        fn.argtypes, fn.restype = [ctypes.c_void_p, ptr, ptr], ctypes.c_int
        gg = np.ascontiguousarray(np.asarray(g, dtype=b.dtype).reshape(-1))
        if gg.size != self.record.qp.nv:
            raise DesignError("g", f"has {gg.size} entries; the QP has {self.record.qp.nv}")
        z = np.zeros(self.record.qp.nv, dtype=b.dtype)
        status = int(fn(b._wsp(), gg, z))
        return z.astype(float), status

    def simulate(self, steps: int, **hooks: Any):
        """``steps`` periods of this compiled controller on the design's nonlinear plant
        (:func:`ofmpc_gen.sim.simulate.simulate`: ``reference``, ``disturbance``, ``x0``,
        ``noise``, ... as keyword arguments) from a fresh ``init``; a SimResult."""
        from .sim.simulate import simulate
        self.init()
        return simulate(self.record.plant, self.binding, self.Ts, steps, **hooks)

    def __repr__(self) -> str:
        return (f"Controller({self.folder!r}, {self.precision}, method "
                f"{self.certificate.get('method', '?')})")


__all__ = ["Controller", "design", "generate", "load"]
