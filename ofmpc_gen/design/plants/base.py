"""What a plant is: named parameters plus a CasADi model built from them.

A plant module defines a :class:`PlantSpec`: its parameters (each with unit,
default and allowed range) and a ``build`` function that turns a full set of
parameter values into a :class:`PlantModel`, i.e. CasADi expressions for

    xdot = f(x, u, d; w)        (w: scheduling variables such as spin speed)
    y    = h(x)

plus the operating point, the coil-current map used for the QP limits and an
optional state transform (for example centre-of-gravity -> sensor coordinates).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping, Optional, Tuple

import numpy as np

from ...errors import DesignError
from ...validate import finite_scalar, int_in, positive


@dataclass(frozen=True)
class Param:
    """One physical parameter of a plant.

    ``lower``/``upper`` bound the allowed values (``lower_open``: strict).
    """

    name: str
    default: float
    unit: str
    doc: str
    lower: Optional[float] = None
    upper: Optional[float] = None
    lower_open: bool = False

    def check(self, value) -> float:
        """``value`` as a float inside this parameter's range, or DesignError naming the
        parameter."""
        return finite_scalar(self.name, value, lower=self.lower, upper=self.upper,
                             lower_open=self.lower_open)


def positive_param(name: str, default: float, unit: str, doc: str) -> Param:
    """A strictly positive parameter (masses, gaps, areas, ...)."""
    return Param(name, default, unit, doc, lower=0.0, lower_open=True)


@dataclass(frozen=True)
class CoilMap:
    """Coil currents i = i0 + Ku u, limited to i_min <= i <= i_max.

    ``i_min`` is None when the lower limit is not a QP constraint (the plant
    model clips negative coil currents at zero instead, i.e. the coil switches
    off, as in the seed's single-axis rig).
    """

    Ku: np.ndarray
    i0: np.ndarray
    i_max: float
    i_min: Optional[float] = 0.0


@dataclass(frozen=True)
class PlantModel:
    """A plant instance: CasADi symbols and expressions with numeric parameters.

    Optional parts: ``coil`` (coil-current limits), ``input_limits`` ((u_min, u_max),
    absolute), ``state_transform`` / ``dist_transform`` (preferred coordinates),
    ``output_scale`` (the outputs' physical size: the alpha rule's scale), ``sensor_range``
    (|y - y0| a measurement can have; beyond it the controller takes a sensor fault;
    default output_scale, with a notice), ``controlled`` (names of the controlled outputs;
    default all), ``input_units`` / ``output_units`` (for messages and the C header),
    ``synchronous`` (pairs of disturbance channels a rotor's unbalance drives, turning at
    the spin speed ``w[spin_input]`` [rad/s]; used by ``--set unbalance=true``,
    :mod:`ofmpc_gen.design.synchronous`).
    """

    name: str
    params: Mapping[str, float]
    x: ca.SX
    u: ca.SX
    d: ca.SX
    w: ca.SX
    xdot: ca.SX
    y: ca.SX
    state_names: Tuple[str, ...]
    input_names: Tuple[str, ...]
    dist_names: Tuple[str, ...]
    output_names: Tuple[str, ...]
    x0: np.ndarray
    u0: np.ndarray
    d0: np.ndarray
    w0: np.ndarray
    coil: Optional[CoilMap] = None
    state_transform: Optional[np.ndarray] = None
    transformed_state_names: Optional[Tuple[str, ...]] = None
    dist_transform: Optional[np.ndarray] = None
    output_scale: Optional[np.ndarray] = None
    sensor_range: Optional[np.ndarray] = None
    controlled: Optional[Tuple[str, ...]] = None
    input_limits: Optional[Tuple[np.ndarray, np.ndarray]] = None
    input_units: Optional[Tuple[str, ...]] = None
    output_units: Optional[Tuple[str, ...]] = None
    synchronous: Optional[Tuple[Tuple[str, str], ...]] = None
    spin_input: int = 0

    @property
    def nx(self) -> int:
        """States."""
        return int(self.x.numel())

    @property
    def nu(self) -> int:
        """Inputs."""
        return int(self.u.numel())

    @property
    def nd(self) -> int:
        """Disturbances."""
        return int(self.d.numel())

    @property
    def ny(self) -> int:
        """Outputs."""
        return int(self.y.numel())

    def f_function(self) -> "ca.Function":
        """CasADi function (x, u, d, w) -> xdot."""
        import casadi as ca
        return ca.Function(f"{self.name}_f", [self.x, self.u, self.d, self.w], [self.xdot],
                           ["x", "u", "d", "w"], ["xdot"])

    def h_function(self) -> "ca.Function":
        """CasADi function x -> y."""
        import casadi as ca
        return ca.Function(f"{self.name}_h", [self.x], [self.y], ["x"], ["y"])


@dataclass(frozen=True)
class PlantSpec:
    """A registered plant: parameters, defaults and a builder.

    Parameters
    ----------
    name : str
        Registry name (``amb_cone``).
    description : str
        One line for ``cli.py plants``.
    params : tuple of Param
        Every physical parameter, with unit and default.
    build : callable
        ``build(values: dict[str, float]) -> PlantModel``.
    design_defaults : mapping
        Default design options for this plant (Ts, N, M, weights, noise...).
    schedule_ranges : mapping
        Parameter name -> (lo, hi): the range ``generate --schedule NAME`` covers when it
        is given without one (a parameter that is also a run-time input w, such as the
        spin speed).
    """

    name: str
    description: str
    params: Tuple[Param, ...]
    build: Callable[[Mapping[str, float]], PlantModel]
    design_defaults: Mapping[str, object] = field(default_factory=dict)
    schedule_ranges: Mapping[str, Tuple[float, float]] = field(default_factory=dict)

    def param(self, name: str) -> Param:
        """The :class:`Param` called ``name`` (KeyError if none)."""
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)

    def defaults(self) -> dict:
        """{name: default value} of every parameter."""
        return {p.name: p.default for p in self.params}

    def instantiate(self, overrides: Optional[Mapping[str, object]] = None) -> PlantModel:
        """Validate parameter overrides and build the model."""
        values = self.defaults()
        names = set(values)
        for key, val in (overrides or {}).items():
            if key not in names:
                raise DesignError(key, f"is not a parameter of plant {self.name!r}; "
                                       f"known: {', '.join(sorted(names))}")
            values[key] = val
        checked = {p.name: p.check(values[p.name]) for p in self.params}
        try:
            return self.build(checked)
        except DesignError:
            raise
        except Exception as exc:   # the plant's own code failed: one line, naming it
            raise DesignError("plant", f"{self.name}: build() failed for parameters "
                                       f"{checked}: {type(exc).__name__}: {exc}") from None


def rk4_step(plant: PlantModel, Ts: float, substeps: int = 4,
             name: Optional[str] = None) -> "ca.Function":
    """CasADi function (x, u, d, w) -> x after Ts: RK4 with ``substeps`` sub-steps.

    Inputs, disturbances and scheduling variables are held over the period (zero-order
    hold).  The simulator (:mod:`ofmpc_gen.sim`) runs this function and the code
    generator turns the same function into the C plant, so both integrate identically.
    """
    import casadi as ca
    Ts = positive("Ts", Ts)
    substeps = int_in("substeps", substeps, 1, 1000)
    f = plant.f_function()
    h = Ts / substeps
    x = ca.SX.sym("x", plant.nx)
    u, d, w = (ca.SX.sym(n, s.numel()) for n, s in (("u", plant.u), ("d", plant.d), ("w", plant.w)))
    xk = x
    for _ in range(substeps):
        k1 = f(xk, u, d, w)
        k2 = f(xk + h / 2 * k1, u, d, w)
        k3 = f(xk + h / 2 * k2, u, d, w)
        k4 = f(xk + h * k3, u, d, w)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name or f"{plant.name}_rk4", [x, u, d, w], [xk], ["x", "u", "d", "w"],
                       ["xnext"])


def check_bias(p: Mapping[str, float]) -> None:
    """The bias current must lie below the coil current limit."""
    if p["i0"] >= p["i_max"]:
        raise DesignError("i0", f"bias current must be below i_max = {p['i_max']:g} A, "
                                f"got {p['i0']:g}")


def as_vector(values, n: int) -> np.ndarray:
    """``values`` as a float vector of length ``n`` (a scalar is broadcast)."""
    a = np.asarray(values, dtype=float).reshape(-1)
    if a.size == 1 and n > 1:
        a = np.full(n, float(a[0]))
    return a
