"""Design options: a frozen :class:`DesignOptions` of typed groups, the ``--set`` parser and
their names (the settings a user writes, :mod:`ofmpc_gen.design.settings`, resolves them
once).

:class:`DesignOptions` holds what sets the problem (name, Ts, N, M, the formulation) and
four groups, each validated where it is built: :class:`WeightOptions` (the cost),
:class:`EstimationOptions` (the estimator and its disturbance model),
:class:`ConstraintOptions` (limits, output rows, targets) and
:class:`CertificationOptions` (the certificate's region and run).  The user writes every
option by its own name (``--set du_max=0.3``, a config file's key, design.json's
``options``); :meth:`DesignOptions.of` puts it in its group.  Each option's unit and
help text are in its field's metadata: the ``--set`` help (:func:`options_help`) and the
README's option table (:func:`options_table`) are produced from them, so the three
cannot drift apart.  Choices are ``Literal`` types and are checked when a group is
built.  This module imports no numerical library: the command line can parse and check
options before it loads CasADi or SciPy.
"""
from __future__ import annotations

from dataclasses import Field, dataclass, field, fields
from functools import lru_cache
from typing import Any, Dict, Literal, Optional, Tuple, Union, get_args, get_type_hints

from ..errors import DesignError
from ..validate import finite_scalar, int_in
from .plant_defaults import (DEFAULT_HORIZON, DEFAULT_VARIABLES, TAIL_GROWTH, default_horizon,
                             default_moves)

#: A matrix or vector as the user wrote it (JSON lists, frozen into tuples).
Matrix = Union[Tuple[Tuple[float, ...], ...], Tuple[float, ...]]
#: A scalar or one value per channel.
PerChannel = Union[float, Tuple[float, ...]]

EstimatorForm = Literal["predictor", "current"]
ObserverKind = Literal["full", "reduced"]
TargetMode = Literal["exact", "constrained"]
Formulation = Literal["ofmpc", "delta_u"]
CertPrecision = Literal["both", "double"]


def _opt(default, help_text: str, unit: str = ""):
    return field(default=default, metadata={"help": help_text, "unit": unit})


def _settle(group, names: Optional[Tuple[str, ...]] = None) -> None:
    """Freeze a group's lists into tuples and check its choices (``Literal`` fields): all
    its fields, or those in ``names``."""
    hints = get_type_hints(type(group))
    for f in fields(group):
        if names is not None and f.name not in names:
            continue
        value = _freeze(getattr(group, f.name))
        object.__setattr__(group, f.name, value)
        if getattr(hints[f.name], "__origin__", None) is Literal \
                and value not in get_args(hints[f.name]):
            raise DesignError(f.name, f"must be one of {', '.join(get_args(hints[f.name]))}, "
                                      f"got {value!r}")


@dataclass(frozen=True)
class WeightOptions:
    """The cost: the alpha rule (eq. 4.22) or Q and R, the terminal weight P, the
    controlled outputs."""

    alpha: Optional[PerChannel] = _opt(None, "aggressiveness per output in [0, 1], scalar or "
                                             "list (eq. 4.22); or give Q and R")
    Q: Optional[Matrix] = _opt(None, "state weight matrix (instead of alpha)")
    R: Optional[Matrix] = _opt(None, "input weight matrix (instead of alpha)")
    P: Union[str, Matrix] = _opt("dare", "terminal weight: 'dare' (the Riccati weight), 'Q' "
                                         "(the seed's) or a matrix")
    y_frac: float = _opt(0.25, "alpha rule: fraction of the output scale in eq. 4.22a")
    u_frac: float = _opt(0.5, "alpha rule: fraction of u_max in eq. 4.22b")
    u_scale: Optional[float] = _opt(None, "alpha rule: the input scale u_max of eq. 4.22b "
                                          "(default i_max - i0, or half the u_min..u_max "
                                          "span)", "input units")
    y_scale: Optional[PerChannel] = _opt(None, "alpha rule: the output scale of eq. 4.22a "
                                               "(default the plant's output_scale, else 1)",
                                         "output units")
    controlled: Optional[Tuple[Union[str, int], ...]] = _opt(
        None, "the controlled outputs (names or indices; at most as many as inputs; the "
              "others are measured only); default the plant's, else all")

    def __post_init__(self):
        _settle(self)
        _check_alpha(self.alpha)
        if isinstance(self.controlled, (str, int)):
            object.__setattr__(self, "controlled", (self.controlled,))


@dataclass(frozen=True)
class EstimationOptions:
    """The estimator: noise covariances (or variances), Doyle's rho, its form, the observer,
    the disturbance model (Bd, Cd) and unbalance rejection."""

    W0: Optional[Matrix] = _opt(None, "process noise covariance of [x; d] (instead of var_wx, "
                                      "var_wd)")
    V0: Optional[Matrix] = _opt(None, "measurement noise covariance (instead of var_wn)")
    var_wx: PerChannel = _opt(0.0, "state process-noise variance (scalar or list)")
    var_wd: Optional[PerChannel] = _opt(None, "disturbance process-noise variance (scalar or "
                                              "list; default (1 % of the d whose steady-state "
                                              "effect is y_range)^2: free of d's units)",
                                        "disturbance units^2")
    var_wn: Optional[PerChannel] = _opt(None, "measurement noise variance (scalar or list; "
                                              "default (1 % of y_range, else of y_scale)^2, "
                                              "the certification run's noise)",
                                        "output units^2")
    unbalance: bool = _opt(False, "unbalance rejection: estimate the disturbance that turns "
                                  "with the rotor (the plant's synchronous pairs, at its "
                                  "speed omega) and hold the outputs still against it "
                                  "(docs/scheduling.md)")
    var_ws: Optional[PerChannel] = _opt(None, "process-noise variance of the rotating "
                                              "unbalance states (default 100 var_wd of their "
                                              "channels)")
    rho: float = _opt(0.0, "Doyle robustification, W = W0 + rho^2 Baug Baug' (rho >= 0)")
    estimator: EstimatorForm = _opt("predictor", "'predictor' (the seed's form) or 'current' "
                                                 "(filter form)")
    observer: ObserverKind = _opt("full", "'full' or 'reduced' (measured positions + filtered "
                                          "derivatives; only d estimated)")
    pid_tau_inv: Optional[PerChannel] = _opt(None, "derivative-filter bandwidths 1/tau_f of the "
                                                   "reduced observer and the PD read-off "
                                                   "(default 2500, at most 1 / Ts)", "1/s")
    Bd: Optional[Matrix] = _opt(None, "disturbance input matrix (default: the plant's; where "
                                      "nd < ny with Cd on the controlled outputs)")
    Cd: Optional[Matrix] = _opt(None, "disturbance output matrix (default: 0)")

    def __post_init__(self):
        _settle(self)
        object.__setattr__(self, "rho", finite_scalar("rho", self.rho, lower=0.0))


@dataclass(frozen=True)
class ConstraintOptions:
    """What the controller keeps: input limits and rates, the soft output rows, the
    targets' mode, the measurements' physical range."""

    target: TargetMode = _opt("exact", "'exact' (eq. 2.11) or 'constrained' (small QP keeping "
                                       "u_t inside the coil limits)")
    target_share: float = _opt(1.0, "target=constrained: share of every input limit the "
                                    "steady-state targets may use, in (0, 1]; the rest is "
                                    "left for regulation (an unstable plant needs some)")
    y_min: Optional[PerChannel] = _opt(None, "lower output limit (absolute; with y_max) on the "
                                             "predictions: soft QP rows (y_soft, y_horizon)",
                                       "output units")
    y_max: Optional[PerChannel] = _opt(None, "upper output limit (absolute; with y_min)",
                                       "output units")
    y_horizon: Optional[int] = _opt(None, "output rows on the predictions k = 1..y_horizon "
                                          "(default N): fewer rows, a smaller generated "
                                          "solver")
    y_soft: float = _opt(0.05, "give of the output rows, relative: on an output's best "
                               "reached step a lone active row yields y_soft / (1 + y_soft) "
                               "of the violation the unconstrained move would have (soft "
                               "rows keep the QP feasible from every state); in (0, 1], "
                               "smaller is stiffer and harder to certify in float")
    du_max: Optional[PerChannel] = _opt(None, "input-rate limit |u_k - u_{k-1}| (eq. 2.23), "
                                              "adds QP rows", "input units")
    u_min: Optional[PerChannel] = _opt(None, "lower limit of each input (absolute; with u_max; "
                                             "besides any coil map)", "input units")
    u_max: Optional[PerChannel] = _opt(None, "upper limit of each input (absolute; with u_min)",
                                       "input units")
    y_range: Optional[Union[str, PerChannel]] = _opt(
        None, "physical range of each measurement: |y - y0| beyond it is a sensor fault (default "
              "the plant's sensor_range, else output_scale; 'off': no check)", "output units")

    def __post_init__(self):
        _settle(self)
        if self.y_horizon is not None:
            object.__setattr__(self, "y_horizon", int_in("y_horizon", self.y_horizon, 1, 500))
        object.__setattr__(self, "y_soft", finite_scalar("y_soft", self.y_soft, lower=0.0,
                                                         lower_open=True, upper=1.0))
        object.__setattr__(self, "target_share", finite_scalar(
            "target_share", self.target_share, lower=0.0, lower_open=True, upper=1.0))
        if isinstance(self.y_range, str) and self.y_range != "off":
            raise DesignError("y_range", f"must be numbers or 'off', got {self.y_range!r}")


@dataclass(frozen=True)
class CertificationOptions:
    """What the certificate covers: the declared region and the certification run, and the
    precisions certified."""

    cert_offset: float = _opt(0.4, "certification run: initial offset of every output, as a "
                                   "fraction of y_range (or y_scale)")
    region_x: Optional[PerChannel] = _opt(None, "certified region: half-widths of the state "
                                                "estimate (design coordinates; default from "
                                                "the plant)")
    region_d: Optional[PerChannel] = _opt(None, "certified region: half-widths of the "
                                                "disturbance estimate (default: the "
                                                "actuators' reach)")
    region_r: Optional[PerChannel] = _opt(None, "certified region: half-widths of the "
                                                "references (default a quarter of the range)")
    cert_pulse: float = _opt(1.0, "certification run: disturbance pulses, as a fraction of "
                                  "the actuators' static reach")
    precision: CertPrecision = _opt("both", "precisions certified: 'both' (double and float) "
                                            "or 'double' (for a double-precision FPU, when "
                                            "float cannot be certified; a float build stops "
                                            "with #error)")

    def __post_init__(self):
        _settle(self)
        for key in ("cert_offset", "cert_pulse"):
            object.__setattr__(self, key, finite_scalar(key, getattr(self, key), lower=0.0,
                                                        upper=10.0))


#: The groups of :class:`DesignOptions`: attribute name -> class.
GROUPS = {"weights": WeightOptions, "estimation": EstimationOptions,
          "constraints": ConstraintOptions, "certification": CertificationOptions}

#: Every option in the order of the ``--set`` help, the README table and design.json's
#: ``options`` (a checked-in design.json is compared byte for byte; tested to hold every
#: option once).
OPTION_ORDER = ("name", "Ts", "N", "M", "alpha", "Q", "R", "P", "y_frac", "u_frac", "u_scale",
                "y_scale", "controlled", "W0", "V0", "var_wx", "var_wd", "var_wn",
                "unbalance", "var_ws", "rho", "estimator", "observer", "pid_tau_inv",
                "target", "target_share", "y_min", "y_max", "y_horizon", "y_soft", "du_max",
                "u_min", "u_max", "y_range", "cert_offset", "region_x", "region_d",
                "region_r", "cert_pulse", "precision", "Bd", "Cd", "check_stability",
                "formulation")


@dataclass(frozen=True)
class DesignOptions:
    """Every design option of the offset-free MPC, validated where it can be without the plant.

    The problem's own settings are fields; the rest are in the groups :attr:`weights`,
    :attr:`estimation`, :attr:`constraints` and :attr:`certification`.  Build one from
    options by name with :meth:`of` (or :func:`ofmpc_gen.design.settings.resolve`, which
    applies the plant's defaults).  Fields hold what the user gave (matrices and lists
    frozen into tuples);
    the design stages check shapes against the plant.  ``None`` means "derive it" (see
    each field's help).
    """

    name: Optional[str] = _opt(None, "controller name used as C prefix (default: the plant name)")
    Ts: Optional[float] = _opt(None, "sampling time", "s")
    N: Optional[int] = _opt(None, "prediction horizon (steps; default 30 for a stable "
                                  "plant; an unstable one: M plus the most steps in which "
                                  "its fastest unstable mode grows at most 10-fold, at most "
                                  "30)")
    M: Optional[int] = _opt(None, "control moves, 1 <= M <= N; inputs frozen at u_t after move "
                                  "M-1 (default about 10 decision variables: "
                                  "round(10 / inputs), at most N)")
    check_stability: bool = _opt(True, "refuse a design whose unconstrained loop A - B K is "
                                       "not stable (false: for analysis only; such a design "
                                       "cannot be generated)")
    formulation: Formulation = _opt("ofmpc", "'ofmpc' (targets + input disturbance) or "
                                             "'delta_u' (section 2.6: R weighs the moves "
                                             "u_k - u_(k-1), Bd = B, Cd = 0; P=dare is the "
                                             "delta-u model's Riccati weight)")
    weights: WeightOptions = field(default_factory=WeightOptions)
    estimation: EstimationOptions = field(default_factory=EstimationOptions)
    constraints: ConstraintOptions = field(default_factory=ConstraintOptions)
    certification: CertificationOptions = field(default_factory=CertificationOptions)

    def __post_init__(self):
        _settle(self, tuple(f.name for f in _own_fields()))
        if self.Ts is None:
            raise DesignError("Ts", "no sampling time: give --set Ts=<seconds>")
        object.__setattr__(self, "Ts", finite_scalar("Ts", self.Ts, lower=0.0, lower_open=True))
        if self.N is not None:     # None: chosen with the plant (with_plant)
            object.__setattr__(self, "N", int_in("N", self.N, 1, 500))
        if self.M is not None:
            M = int_in("M", self.M, 1)
            if self.N is not None and M > self.N:
                raise DesignError("M", f"must satisfy 1 <= M <= N = {self.N}, got {M}")
            object.__setattr__(self, "M", M)
        if self.constraints.y_horizon is not None and self.N is not None:
            int_in("y_horizon", self.constraints.y_horizon, 1, self.N)
        name = self.name
        if not isinstance(name, str) or not name.isidentifier() or not name.isascii() \
                or name.startswith("_"):
            raise DesignError("name", f"must be a C identifier (letters, digits, _), got {name!r}")

    @classmethod
    def of(cls, **values) -> "DesignOptions":
        """The options from values by option name (``--set`` keys), each put in its group.

        Raises
        ------
        DesignError
            Naming an unknown option, or a value that is not allowed.
        """
        where = _group_of()
        parts: Dict[str, dict] = {g: {} for g in GROUPS}
        top = {}
        for key, value in values.items():
            if key not in where:
                raise DesignError(key, f"unknown option; design options: "
                                       f"{', '.join(sorted(where))}")
            (top if where[key] is None else parts[where[key]])[key] = value
        return cls(**top, **{g: GROUPS[g](**parts[g]) for g in GROUPS})

    def value(self, name: str) -> Any:
        """The option called ``name`` (in its group or of the problem)."""
        group = _group_of().get(name, "")
        if group == "":
            raise DesignError(name, "unknown option")
        return getattr(self if group is None else getattr(self, group), name)

    def with_plant(self, nu: int, radius: float) -> "DesignOptions":
        """These options with the horizon and the moves set: as given, else from the plant
        (``nu`` inputs, open-loop spectral radius ``radius`` per period):
        :func:`default_moves` and :func:`default_horizon`."""
        if self.N is not None and self.M is not None:
            return self
        M = self.M if self.M is not None else default_moves(self.N or 500, nu)
        N = self.N if self.N is not None else default_horizon(radius, M)
        return self.replace(N=N, M=min(M, N))

    def to_json_dict(self) -> dict:
        """The options by name as JSON values (tuples as lists), in :data:`OPTION_ORDER`."""
        return {name: _thaw(self.value(name)) for name in OPTION_ORDER}

    def replace(self, **changes) -> "DesignOptions":
        """A copy with some options (by name) changed, validated again."""
        return DesignOptions.of(**{**{n: self.value(n) for n in OPTION_ORDER}, **changes})


def _own_fields() -> Tuple[Field, ...]:
    """The problem's own fields of :class:`DesignOptions` (not the groups)."""
    return tuple(f for f in fields(DesignOptions) if f.name not in GROUPS)


@lru_cache(maxsize=None)
def _group_of() -> Dict[str, Optional[str]]:
    """Option name -> its group's attribute (None: a field of DesignOptions itself)."""
    out: Dict[str, Optional[str]] = {f.name: None for f in _own_fields()}
    for g, cls in GROUPS.items():
        out.update({f.name: g for f in fields(cls)})
    return out


def option_fields() -> Tuple[Field, ...]:
    """Every option's field (name, default, help and unit in its metadata), in
    :data:`OPTION_ORDER`."""
    by_name = {f.name: f for f in _own_fields()}
    for cls in GROUPS.values():
        by_name.update({f.name: f for f in fields(cls)})
    return tuple(by_name[n] for n in OPTION_ORDER)


def _freeze(v):
    if isinstance(v, list):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v):
    if isinstance(v, tuple):
        return [_thaw(x) for x in v]
    return v


def _check_alpha(alpha) -> None:
    """Range check of a scalar or flat-list alpha; the length is checked against the plant."""
    if alpha is None:
        return
    values = alpha if isinstance(alpha, tuple) else (alpha,)
    for a in values:
        if isinstance(a, tuple):
            raise DesignError("alpha", f"must be a number or a list of numbers, got "
                                       f"{_thaw(alpha)!r}")
        v = finite_scalar("alpha", a)
        if not 0.0 <= v <= 1.0:
            raise DesignError("alpha", f"every value must be in [0, 1], got {_thaw(alpha)!r}")


def choices() -> dict:
    """Option name -> allowed words, from the ``Literal`` field types."""
    hints: Dict[str, Any] = {}
    for cls in (DesignOptions, *GROUPS.values()):
        hints.update(get_type_hints(cls))
    return {f.name: get_args(hints[f.name]) for f in option_fields()
            if getattr(hints[f.name], "__origin__", None) is Literal}


def option_names() -> Tuple[str, ...]:
    """Names of every design option."""
    return OPTION_ORDER


__all__ = ["CertificationOptions", "ConstraintOptions", "DEFAULT_HORIZON", "DEFAULT_VARIABLES",
           "DesignOptions", "EstimationOptions", "GROUPS", "OPTION_ORDER", "TAIL_GROWTH",
           "WeightOptions", "choices", "default_horizon", "default_moves", "option_fields",
           "option_names"]
