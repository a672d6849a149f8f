"""Design options: one frozen :class:`DesignOptions`, the ``--set`` parser and resolution.

Every option is a field of :class:`DesignOptions` with its unit and help text in the
field metadata; the command line's ``--set`` help (:func:`options_help`) and the
README's option table (:func:`options_table`) are produced from those fields, so the
three cannot drift apart.  Choices are ``Literal`` types and are checked when the
options are built.  This module imports no numerical library: the command line can
parse and check options before it loads CasADi or SciPy.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal, Mapping, Optional, Tuple, Union, get_args, get_type_hints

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


def _opt(default, help_text: str, unit: str = "", group: str = "design"):
    return field(default=default, metadata={"help": help_text, "unit": unit, "group": group})


@dataclass(frozen=True)
class DesignOptions:
    """Every design option of the offset-free MPC, validated where it can be without the plant.

    Fields hold what the user gave (matrices and lists frozen into tuples); the design
    stages check shapes against the plant.  ``None`` means "derive it" (see each
    field's help).  Build one with :func:`resolve`, which applies the plant's defaults.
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
    alpha: Optional[PerChannel] = _opt(None, "aggressiveness per output in [0, 1], scalar or "
                                             "list (eq. 4.22); or give Q and R", group="weights")
    Q: Optional[Matrix] = _opt(None, "state weight matrix (instead of alpha)", group="weights")
    R: Optional[Matrix] = _opt(None, "input weight matrix (instead of alpha)", group="weights")
    P: Union[str, Matrix] = _opt("dare", "terminal weight: 'dare' (the Riccati weight), 'Q' "
                                         "(the seed's) or a matrix", group="weights")
    y_frac: float = _opt(0.25, "alpha rule: fraction of the output scale in eq. 4.22a",
                         group="weights")
    u_frac: float = _opt(0.5, "alpha rule: fraction of u_max in eq. 4.22b", group="weights")
    u_scale: Optional[float] = _opt(None, "alpha rule: the input scale u_max of eq. 4.22b "
                                          "(default i_max - i0, or half the u_min..u_max "
                                          "span)", "input units", group="weights")
    y_scale: Optional[PerChannel] = _opt(None, "alpha rule: the output scale of eq. 4.22a "
                                               "(default the plant's output_scale, else 1)",
                                         "output units", group="weights")
    controlled: Optional[Tuple[Union[str, int], ...]] = _opt(
        None, "the controlled outputs (names or indices; at most as many as inputs; the "
              "others are measured only); default the plant's, else all", group="weights")
    W0: Optional[Matrix] = _opt(None, "process noise covariance of [x; d] (instead of var_wx, "
                                      "var_wd)", group="estimator")
    V0: Optional[Matrix] = _opt(None, "measurement noise covariance (instead of var_wn)",
                                group="estimator")
    var_wx: PerChannel = _opt(0.0, "state process-noise variance (scalar or list)",
                              group="estimator")
    var_wd: Optional[PerChannel] = _opt(None, "disturbance process-noise variance (scalar or "
                                              "list; default (1 % of the d whose steady-state "
                                              "effect is y_range)^2: free of d's units)",
                                        "disturbance units^2", group="estimator")
    var_wn: Optional[PerChannel] = _opt(None, "measurement noise variance (scalar or list; "
                                              "default (1 % of y_range, else of y_scale)^2, "
                                              "the certification run's noise)",
                                        "output units^2", group="estimator")
    unbalance: bool = _opt(False, "unbalance rejection: estimate the disturbance that turns "
                                  "with the rotor (the plant's synchronous pairs, at its "
                                  "speed omega) and hold the outputs still against it "
                                  "(docs/scheduling.md)", group="estimator")
    var_ws: Optional[PerChannel] = _opt(None, "process-noise variance of the rotating "
                                              "unbalance states (default 100 var_wd of their "
                                              "channels)", group="estimator")
    rho: float = _opt(0.0, "Doyle robustification, W = W0 + rho^2 Baug Baug' (rho >= 0)",
                      group="estimator")
    estimator: EstimatorForm = _opt("predictor", "'predictor' (the seed's form) or 'current' "
                                                 "(filter form)", group="estimator")
    observer: ObserverKind = _opt("full", "'full' or 'reduced' (measured positions + filtered "
                                          "derivatives; only d estimated)", group="estimator")
    pid_tau_inv: Optional[PerChannel] = _opt(None, "derivative-filter bandwidths 1/tau_f of the "
                                                   "reduced observer and the PD read-off "
                                                   "(default 2500, at most 1 / Ts)", "1/s",
                                             group="estimator")
    target: TargetMode = _opt("exact", "'exact' (eq. 2.11) or 'constrained' (small QP keeping "
                                       "u_t inside the coil limits)", group="constraints")
    target_share: float = _opt(1.0, "target=constrained: share of every input limit the "
                                    "steady-state targets may use, in (0, 1]; the rest is "
                                    "left for regulation (an unstable plant needs some)",
                               group="constraints")
    y_min: Optional[PerChannel] = _opt(None, "lower output limit (absolute; with y_max) on the "
                                             "predictions: soft QP rows (y_soft, y_horizon)",
                                       "output units", group="constraints")
    y_max: Optional[PerChannel] = _opt(None, "upper output limit (absolute; with y_min)",
                                       "output units", group="constraints")
    y_horizon: Optional[int] = _opt(None, "output rows on the predictions k = 1..y_horizon "
                                          "(default N): fewer rows, a smaller generated "
                                          "solver", group="constraints")
    y_soft: float = _opt(0.05, "give of the output rows, relative: on an output's best "
                               "reached step a lone active row yields y_soft / (1 + y_soft) "
                               "of the violation the unconstrained move would have (soft "
                               "rows keep the QP feasible from every state); in (0, 1], "
                               "smaller is stiffer and harder to certify in float",
                         group="constraints")
    du_max: Optional[PerChannel] = _opt(None, "input-rate limit |u_k - u_{k-1}| (eq. 2.23), "
                                              "adds QP rows", "input units",
                                        group="constraints")
    u_min: Optional[PerChannel] = _opt(None, "lower limit of each input (absolute; with u_max; "
                                             "besides any coil map)", "input units",
                                       group="constraints")
    u_max: Optional[PerChannel] = _opt(None, "upper limit of each input (absolute; with u_min)",
                                       "input units", group="constraints")
    y_range: Optional[Union[str, PerChannel]] = _opt(
        None, "physical range of each measurement: |y - y0| beyond it is a sensor fault (default "
              "the plant's sensor_range, else output_scale; 'off': no check)", "output units",
        group="constraints")
    cert_offset: float = _opt(0.4, "certification run: initial offset of every output, as a "
                                   "fraction of y_range (or y_scale)", group="certification")
    region_x: Optional[PerChannel] = _opt(None, "certified region: half-widths of the state "
                                                "estimate (design coordinates; default from "
                                                "the plant)", group="certification")
    region_d: Optional[PerChannel] = _opt(None, "certified region: half-widths of the "
                                                "disturbance estimate (default: the "
                                                "actuators' reach)", group="certification")
    region_r: Optional[PerChannel] = _opt(None, "certified region: half-widths of the "
                                                "references (default a quarter of the range)",
                                          group="certification")
    cert_pulse: float = _opt(1.0, "certification run: disturbance pulses, as a fraction of "
                                  "the actuators' static reach", group="certification")
    precision: CertPrecision = _opt("both", "precisions certified: 'both' (double and float) "
                                            "or 'double' (for a double-precision FPU, when "
                                            "float cannot be certified; a float build stops "
                                            "with #error)", group="certification")
    Bd: Optional[Matrix] = _opt(None, "disturbance input matrix (default: the plant's; where "
                                      "nd < ny with Cd on the controlled outputs)",
                                group="estimator")
    Cd: Optional[Matrix] = _opt(None, "disturbance output matrix (default: 0)", group="estimator")
    check_stability: bool = _opt(True, "refuse a design whose unconstrained loop A - B K is "
                                       "not stable (false: for analysis only; such a design "
                                       "cannot be generated)")
    formulation: Formulation = _opt("ofmpc", "'ofmpc' (targets + input disturbance) or "
                                             "'delta_u' (section 2.6: R weighs the moves "
                                             "u_k - u_(k-1), Bd = B, Cd = 0; P=dare is the "
                                             "delta-u model's Riccati weight)")

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _freeze(getattr(self, f.name)))
        for key, allowed in choices().items():
            if getattr(self, key) not in allowed:
                raise DesignError(key, f"must be one of {', '.join(allowed)}, "
                                       f"got {getattr(self, key)!r}")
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
        object.__setattr__(self, "rho", finite_scalar("rho", self.rho, lower=0.0))
        if self.y_horizon is not None:
            object.__setattr__(self, "y_horizon", int_in("y_horizon", self.y_horizon, 1,
                                                         self.N or 500))
        object.__setattr__(self, "y_soft", finite_scalar("y_soft", self.y_soft, lower=0.0,
                                                         lower_open=True, upper=1.0))
        _check_alpha(self.alpha)
        object.__setattr__(self, "target_share", finite_scalar(
            "target_share", self.target_share, lower=0.0, lower_open=True, upper=1.0))
        for key in ("cert_offset", "cert_pulse"):
            object.__setattr__(self, key, finite_scalar(key, getattr(self, key), lower=0.0,
                                                        upper=10.0))
        if isinstance(self.controlled, (str, int)):
            object.__setattr__(self, "controlled", (self.controlled,))
        if isinstance(self.y_range, str) and self.y_range != "off":
            raise DesignError("y_range", f"must be numbers or 'off', got {self.y_range!r}")
        name = self.name
        if not isinstance(name, str) or not name.isidentifier() or not name.isascii() \
                or name.startswith("_"):
            raise DesignError("name", f"must be a C identifier (letters, digits, _), got {name!r}")

    def with_plant(self, nu: int, radius: float) -> "DesignOptions":
        """These options with the horizon and the moves set: as given, else from the plant
        (``nu`` inputs, open-loop spectral radius ``radius`` per period):
        :func:`default_moves` and :func:`default_horizon`."""
        if self.N is not None and self.M is not None:
            return self
        M = self.M if self.M is not None else default_moves(self.N or 500, nu)
        N = self.N if self.N is not None else default_horizon(radius, M)
        return replace(self, N=N, M=min(M, N))

    def to_json_dict(self) -> dict:
        """The options as JSON values (tuples as lists)."""
        return {f.name: _thaw(getattr(self, f.name)) for f in fields(self)}

    def replace(self, **changes) -> "DesignOptions":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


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
            raise DesignError("alpha", f"must be a number or a list of numbers, got {_thaw(alpha)!r}")
        v = finite_scalar("alpha", a)
        if not 0.0 <= v <= 1.0:
            raise DesignError("alpha", f"every value must be in [0, 1], got {_thaw(alpha)!r}")


def choices() -> dict:
    """Option name -> allowed words, from the ``Literal`` field types."""
    hints = get_type_hints(DesignOptions)
    return {f.name: get_args(hints[f.name]) for f in fields(DesignOptions)
            if getattr(hints[f.name], "__origin__", None) is Literal}


def option_names() -> Tuple[str, ...]:
    """Names of every design option."""
    return tuple(f.name for f in fields(DesignOptions))


def _describe(f) -> str:
    unit = f.metadata.get("unit", "")
    return f.metadata["help"] + (f" [{unit}]" if unit else "")


def options_help() -> str:
    """One line per option for ``--set`` help: name, default, unit and meaning."""
    return "\n".join(f"  {f.name:<12} {_describe(f)} (default {f.default!r})"
                     for f in fields(DesignOptions))


def options_table() -> str:
    """The README's Markdown table of the design options (tested to match the README)."""
    rows = ["| option | default | meaning |", "|---|---|---|"]
    for f in fields(DesignOptions):
        default = "-" if f.default is None else f"`{f.default!r}`"
        rows.append(f"| `{f.name}` | {default} | {_describe(f).replace('|', '/')} |")
    return "\n".join(rows)


def parse_value(text: str) -> Any:
    """A --set value: JSON (numbers, lists, true/false) or a bare word."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        pass
    try:
        return float(text)  # accepts 'nan', 'inf' so that validation can name them
    except ValueError:
        return text


def load_config(path: Optional[str]) -> dict:
    """A JSON object of KEY: VALUE design settings (the same keys as --set)."""
    if path is None:
        return {}
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise DesignError("--config", f"cannot read {path!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise DesignError("--config", f"{path!r} is not UTF-8 text") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DesignError("--config", f"{path!r} is not valid JSON (line {exc.lineno}, column "
                                      f"{exc.colno}: {exc.msg})") from None
    if not isinstance(data, dict):
        raise DesignError("--config", f"{path!r} must hold a JSON object of KEY: VALUE settings")
    return data


def parse_sets(items) -> dict:
    """['Ts=1e-3', 'alpha=[0.2,0.2,0.2,0.2,0.2]'] -> {'Ts': 0.001, 'alpha': [...]}"""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise DesignError("--set", f"expected KEY=VALUE, got {item!r}")
        key, _, val = item.partition("=")
        key = key.strip()
        if not key:
            raise DesignError("--set", f"empty key in {item!r}")
        out[key] = parse_value(val.strip())
    return out


@dataclass(frozen=True)
class ResolvedOptions:
    """Overrides split into plant parameters and validated design options."""

    plant_overrides: Mapping[str, Any]
    options: DesignOptions
    explicit: frozenset


#: The prefix that names a plant parameter in ``--set`` (``plant.M=1.5``: the cart mass,
#: not the design option M); a bare name that is no design option also names one.
PLANT_PREFIX = "plant."

#: A user value of one of these replaces plant defaults of the keys listed.
_REPLACES = {"alpha": ("Q", "R"), "Q": ("alpha",), "R": ("alpha",),
             "var_wx": ("W0",), "var_wd": ("W0",), "var_wn": ("V0",)}


def resolve(spec, overrides: Optional[Mapping[str, Any]]) -> ResolvedOptions:
    """Split ``overrides`` into plant parameters and design options; apply defaults.

    Parameters
    ----------
    spec : PlantSpec
        The plant (its parameter names and ``design_defaults``).
    overrides : mapping
        ``--set``-style values: plant parameters and design options by name.

    Raises
    ------
    DesignError
        Naming an unknown key (with the known ones) or an invalid option.
    """
    overrides = dict(overrides or {})
    pnames = {p.name for p in spec.params}
    known = option_names()
    plant_ov, design_ov = {}, {}
    for k, v in overrides.items():
        if k.startswith(PLANT_PREFIX):
            name = k[len(PLANT_PREFIX):]
            if name not in pnames:
                raise DesignError(k, f"is not a parameter of plant {spec.name}; its "
                                     f"parameters: {', '.join(sorted(pnames)) or 'none'}")
            if name in plant_ov:
                raise DesignError(k, f"given twice (as {name} and {k})")
            plant_ov[name] = v
        elif k in pnames and k not in known:     # a bare name that is no option
            if k in plant_ov:
                raise DesignError(k, f"given twice (as {k} and {PLANT_PREFIX}{k})")
            plant_ov[k] = v
        else:
            design_ov[k] = v
    unknown = sorted(k for k in design_ov if k not in known)
    if unknown:
        raise DesignError(unknown[0], f"unknown option; design options: "
                                      f"{', '.join(sorted(known))}; plant parameters "
                                      f"of {spec.name}: {', '.join(sorted(pnames))}")
    defaults = dict(spec.design_defaults)
    for key in design_ov:
        for dropped in _REPLACES.get(key, ()):
            defaults.pop(dropped, None)
    values = {**defaults, **design_ov}
    values.setdefault("name", None)
    if values["name"] is None:
        values["name"] = spec.name
    try:
        opts = DesignOptions(**values)
    except TypeError as exc:  # a plant default naming no option: a bug in the plant
        raise DesignError("plant", f"{spec.name}: bad design default ({exc})") from None
    return ResolvedOptions(plant_overrides=plant_ov, options=opts,
                           explicit=frozenset(overrides))


__all__ = ["DEFAULT_HORIZON", "PLANT_PREFIX", "DEFAULT_VARIABLES", "TAIL_GROWTH", "default_horizon", "DesignOptions", "ResolvedOptions", "choices", "default_moves", "load_config", "option_names",
           "options_help", "options_table", "parse_sets", "parse_value", "resolve"]
