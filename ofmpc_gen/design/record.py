"""The design's hand-off: :class:`DesignRecord`, written to and read from design.json.

Everything after the design stage (code generation, certification, the bindings,
verification, the simulations) reads a ``DesignRecord``; :func:`load_record` rebuilds one
from a folder's design.json that equals, to the last bit, the record that wrote it
(JSON floats are printed round-trip exact).  The nonlinear plant is not serialised: it is
rebuilt on demand from its reference and parameters (:attr:`DesignRecord.plant`).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Mapping, Optional, Tuple

import numpy as np

from ..errors import DesignError
from .augment import AugmentedModel, augmented_matrices
from .condense import CondensedQP, PDGains
from .estimator import DerivativeFilter, Estimator
from .limits import InputLimits
from .linear import DiscreteModel
from .options import DesignOptions
from .plant_info import PlantInfo
from .plants.base import CoilMap, PlantModel
from .synchronous import SynchronousModel
from .targets import TargetQp, TargetSelector, target_qp

#: Version of the design.json layout (bump when a key changes meaning).  4: every fact in
#: one place (the name, Ts, N and M at the top level only, the estimator form, rho, the
#: observer and the target mode in ``options`` only).
FORMAT = 4
#: Options kept at the top level of design.json (DESIGN.md section 4), not in ``options``.
TOP_LEVEL_OPTIONS = ("name", "Ts", "N", "M")


@dataclass(frozen=True, eq=False)
class DesignRecord:
    """Everything the generated controller and the Python reference need, frozen.

    Built by :func:`ofmpc_gen.design.build_design`, written by :meth:`to_json`, read back
    by :meth:`from_json` / :func:`load_record`.  Stage results are typed:
    ``model`` (ZOH model in design coordinates), ``aug`` (disturbance-augmented model),
    ``est`` (Kalman gains), ``targets`` (target map), ``qp`` (condensed QP), ``K``
    (first-move gain), ``pd`` and ``dfilter`` (PD read-off, where the state is
    [y; dy/dt]), ``coil`` (coil-current limits), ``limits`` (the QP's input rows, in
    deviations from u0), ``y_scale`` (the alpha rule's output scale) and ``y_range``
    (|y - y0| beyond it is a sensor fault; None: no range check), ``sync`` (the rotating
    unbalance states, :mod:`.synchronous`; None without ``unbalance``).
    """

    name: str
    info: PlantInfo
    options: DesignOptions
    overrides: Mapping[str, Any]
    model: DiscreteModel
    f0: np.ndarray
    aug: AugmentedModel
    est: Estimator
    targets: TargetSelector
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    qp: CondensedQP
    K: np.ndarray
    pd: Optional[PDGains]
    dfilter: Optional[DerivativeFilter]
    coil: Optional[CoilMap]
    limits: Optional[InputLimits]
    y_scale: np.ndarray
    y_range: Optional[np.ndarray]
    #: Spectral radius of the nominal unconstrained loop, full state: A - B K (on
    #: [x; u_prev] in the delta-u form, :func:`~.condense.loop_radius`).  A design-stage
    #: result (an eigenvalue solve, whose last bits depend on the CPU's LAPACK kernel):
    #: computed by ``build_design`` and read back from design.json, never recomputed.
    closed_loop_radius: float
    sync: Optional[SynchronousModel] = None
    live_plant: Optional[PlantModel] = field(default=None, compare=False, repr=False)
    #: What the user should know about defaults the design took (printed by design and
    #: generate; not part of design.json).
    notices: Tuple[str, ...] = field(default=(), compare=False, repr=False)

    @property
    def disturbance_state_names(self) -> Tuple[str, ...]:
        """Names of every disturbance state of dhat: the plant's channels, then the rotating
        unbalance states (``F_x~``, ...)."""
        names = tuple(self.info.dist_names)
        if self.options.formulation == "delta_u":    # Bd = B: one per input (u-hat - u_prev)
            names = tuple(f"d_{u}" for u in self.info.input_names)
        elif len(names) != self.aug.nd_const:          # a Bd of the user's, or added ones
            names = tuple(self._added_name(j) if j >= len(names) else names[j]
                          for j in range(self.aug.nd_const)) \
                if self.options.estimation.Bd is None and self.options.estimation.Cd is None \
                else tuple(f"d{i + 1}" for i in range(self.aug.nd_const))
        if self.sync is None:
            return names
        from .synchronous import state_names
        return names + state_names(names, self.sync.pairs)

    def _added_name(self, j: int) -> str:
        """The name of disturbance state ``j`` that the design added (an output disturbance
        on one output, :func:`~.augment.output_disturbances`): ``dy_<output>``."""
        col = self.aug.Cd[:, j]
        i = int(np.argmax(np.abs(col)))
        return f"dy_{self.info.output_names[i]}"

    def augmented_at(self, omega: float) -> AugmentedModel:
        """The augmented model with the rotating states turning at ``omega`` [rad/s]
        instead of the design speed (the estimator's model when the speed is measured,
        :meth:`ofmpc_gen.design.synchronous.rotation`); the design's own without them."""
        if self.sync is None:
            return self.aug
        from dataclasses import replace
        from .synchronous import rotation
        A = self.aug.Aaug.copy()
        n, ns = A.shape[0], self.sync.ns
        A[n - ns:, n - ns:] = rotation(omega * self.Ts, ns)
        return replace(self.aug, Aaug=A)

    @cached_property
    def target_qp(self) -> TargetQp:
        """The constrained target selector's QP (``target=constrained``, :class:`TargetQp`);
        DesignError when the plant has an integrator or no input limits."""
        return target_qp(self.model, self.targets, self.limits, self.R, self.y_scale,
                         self.options.constraints.target_share)

    def gradient(self, dx: np.ndarray, ut: np.ndarray, dhat: np.ndarray,
                 u_prev: Optional[np.ndarray] = None) -> np.ndarray:
        """The QP's linear term g = F'(x - xt) - H [ut; ...; ut] (+ Gs s with unbalance
        rejection, s the rotating states at the end of ``dhat``; + Gp (u_prev - ut) in the
        delta-u form, u_prev the last command as a deviation from u0)."""
        g = self.qp.gradient(dx, ut, u_prev)
        if self.sync is not None:
            g = g + self.sync.Gs @ np.asarray(dhat, float)[-self.sync.ns:]
        return g

    @property
    def plant(self) -> PlantModel:
        """The nonlinear plant model (the one designed with, or rebuilt from :attr:`info`)."""
        if self.live_plant is None:
            object.__setattr__(self, "live_plant", self.info.build())
        return self.live_plant

    @property
    def plant_ref(self) -> str:
        """How the plant was named: a registry name, a path or ``module:ATTR``."""
        return self.info.ref

    @property
    def N(self) -> int:
        """Prediction horizon [periods]."""
        return self.qp.N

    @property
    def M(self) -> int:
        """Control moves."""
        return self.qp.M

    @property
    def Ts(self) -> float:
        """Sampling time [s]."""
        return self.model.Ts

    @property
    def uses_u_prev(self) -> bool:
        """Whether the QP depends on the last command (rate rows, or the delta-u form's
        gradient): then theta and the certificate's region hold u_prev."""
        return self.options.constraints.du_max is not None or self.qp.Gp is not None

    def controller(self, kind: str = "ofmpc") -> "control.StateSpace":
        """The unconstrained controller as a python-control ``StateSpace`` from the
        measurements (deviations) to the command (the estimator, targets at r = 0 and the
        first-move gain; ``kind="pid"``: the PD read-off with the same estimator),
        discrete with period Ts (:func:`ofmpc_gen.design.loop.controller_ss`)."""
        from .loop import _control, controller_ss
        return _control().ss(*controller_ss(self, kind), self.Ts)

    def loop(self, kind: str = "ofmpc", model=None) -> "control.StateSpace":
        """The closed loop with the design's linear plant (or ``model``) from a signal w
        added to the measurements to ym = y + w: its diagonal is the output sensitivity,
        so margins and Bode plots are one python-control call
        (:func:`ofmpc_gen.design.loop.loop`, the sensitivity scenario's loop)."""
        from .loop import loop
        return loop(self, kind, model)

    def to_dict(self) -> dict:
        """DESIGN.md section 4 keys plus what rebuilds the record (floats round-trip exact)."""
        return record_to_dict(self)

    def to_json(self) -> str:
        """design.json: sorted keys, one space indent, no NaN (written once per record)."""
        return self._json_text

    @cached_property
    def _json_text(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, indent=1, allow_nan=False) + "\n"

    @classmethod
    def from_json(cls, text: str) -> "DesignRecord":
        """The record a design.json text describes (the exact inverse of :meth:`to_json`)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DesignError("design.json", f"is not valid JSON ({exc.msg})") from None
        return record_from_dict(data)


def _mat(a) -> list:
    return np.asarray(a, dtype=float).tolist()


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def record_to_dict(d: DesignRecord) -> dict:
    """The JSON object of design.json for ``d``."""
    i = d.info
    out = {
        "format": FORMAT, "name": d.name, "plant": i.name, "plant_ref": i.ref,
        "params": dict(i.params), "overrides": _jsonable(dict(d.overrides)),
        "options": {k: v for k, v in d.options.to_json_dict().items()
                    if k not in TOP_LEVEL_OPTIONS},
        "Ts": d.Ts, "N": d.N, "M": d.M,
        "A": _mat(d.model.A), "B": _mat(d.model.B), "Bd": _mat(d.aug.Bd), "Cd": _mat(d.aug.Cd),
        "Bd_plant": _mat(d.model.Bd), "C": _mat(d.model.C), "Q": _mat(d.Q), "R": _mat(d.R),
        "P": _mat(d.P), "H": _mat(d.qp.H), "F": _mat(d.qp.F), "G": _mat(d.qp.G),
        "h": _mat(d.qp.h), "K": _mat(d.K), "L": _mat(d.est.L), "Lc": _mat(d.est.Lc),
        "Pcov": _mat(d.est.Pcov), "target": _mat(d.targets.T), "Hsel": _mat(d.targets.Hsel),
        "W": _mat(d.est.W), "V": _mat(d.est.V),
        "state_names": list(d.model.state_names), "plant_state_names": list(i.state_names),
        "input_names": list(i.input_names), "disturbance_names": list(i.dist_names),
        "output_names": list(i.output_names),
        "output_scale": None if i.output_scale is None else _mat(i.output_scale),
        "state_transform": None if i.state_transform is None else _mat(i.state_transform),
        "x0": _mat(i.x0), "u0": _mat(i.u0), "d0": _mat(i.d0), "w0": _mat(i.w0),
        "y0": _mat(i.y0), "input_units": list(i.input_units),
        "output_units": list(i.output_units), "y_scale": _mat(d.y_scale),
        "y_range": None if d.y_range is None else _mat(d.y_range),
        "f0": _mat(d.f0), "estimator_spectral_radius": d.est.spectral_radius,
        "closed_loop_spectral_radius": d.closed_loop_radius,
    }
    if d.qp.E.size:
        out["E"] = _mat(d.qp.E)
    if d.qp.Gp is not None:
        out["Gp"] = _mat(d.qp.Gp)
    if d.qp.y_rows != (0, 0):
        out["y_rows"] = list(d.qp.y_rows)
        out["soft"] = _mat(d.qp.soft)
    if d.coil is not None:
        out.update({"Ku": _mat(d.coil.Ku), "i0": _mat(d.coil.i0), "i_max": d.coil.i_max,
                    "i_min": d.coil.i_min})
    if d.limits is not None:
        lm = d.limits
        out["limits"] = {"A": _mat(lm.A), "up": _mat(lm.up),
                         "lo": None if lm.lo is None else _mat(lm.lo),
                         "u_min": None if lm.u_min is None else _mat(lm.u_min),
                         "u_max": None if lm.u_max is None else _mat(lm.u_max)}
    if d.pd is not None:
        out["pd"] = {"Kp": _mat(d.pd.Kp), "Kd": _mat(d.pd.Kd), "tau_inv": _mat(d.pd.tau_inv),
                     "dropped_coupling": d.pd.coupling}
    if d.dfilter is not None:
        out["dfilter_a"] = _mat(d.dfilter.a)
    if d.sync is not None:
        out["sync"] = d.sync.to_dict()
    return out


def _arr(data: dict, key: str, shape=None) -> np.ndarray:
    a = np.array(data[key], dtype=float)
    return a.reshape(shape) if shape is not None else a


def _opt_arr(v) -> Optional[np.ndarray]:
    return None if v is None else np.array(v, dtype=float)


def _model_from(data: dict):
    """(model, aug, sync) of a design.json object."""
    A = _arr(data, "A")
    nx = A.shape[0]
    C = _arr(data, "C", (-1, nx))
    Bd = _arr(data, "Bd", (nx, -1))
    Cd = _arr(data, "Cd", (C.shape[0], Bd.shape[1]))
    model = DiscreteModel(A=A, B=_arr(data, "B", (nx, -1)), Bd=_arr(data, "Bd_plant", (nx, -1)),
                          C=C, Ts=float(data["Ts"]), state_names=tuple(data["state_names"]))
    sync = SynchronousModel.from_dict(data["sync"]) if "sync" in data else None
    Aaug, Baug, Caug = augmented_matrices(model, Bd, Cd, None if sync is None else sync.Rs)
    aug = AugmentedModel(Aaug=Aaug, Baug=Baug, Caug=Caug, Bd=Bd, Cd=Cd, nx=nx, nd=Bd.shape[1],
                         ns=0 if sync is None else sync.ns)
    return model, aug, sync


def _qp_from(data: dict, nx: int, nu: int) -> CondensedQP:
    """The condensed QP of a design.json object."""
    N, M = int(data["N"]), int(data["M"])
    G = _arr(data, "G", (-1, nu * M))
    E = _arr(data, "E") if "E" in data else np.zeros((G.shape[0], 0) if G.shape[0] else (0, 0))
    Gp = _arr(data, "Gp", (nu * M, nu)) if "Gp" in data else None
    y_rows = tuple(int(v) for v in data["y_rows"]) if "y_rows" in data else (0, 0)
    soft = _arr(data, "soft") if "soft" in data else None
    return CondensedQP(H=_arr(data, "H"), F=_arr(data, "F", (nx, nu * M)), G=G,
                       h=_arr(data, "h"), E=E, N=N, M=M, nu=nu, Gp=Gp, y_rows=y_rows,
                       soft=soft)


def _info_from(data: dict) -> PlantInfo:
    """The plant's :class:`PlantInfo` of a design.json object."""
    return PlantInfo(name=data["plant"], ref=data["plant_ref"], params=dict(data["params"]),
                     state_names=tuple(data["plant_state_names"]),
                     input_names=tuple(data["input_names"]),
                     dist_names=tuple(data["disturbance_names"]),
                     output_names=tuple(data["output_names"]),
                     output_scale=_opt_arr(data["output_scale"]),
                     state_transform=_opt_arr(data["state_transform"]),
                     x0=_arr(data, "x0"), u0=_arr(data, "u0"), d0=_arr(data, "d0"),
                     w0=_arr(data, "w0"), y0=_arr(data, "y0"),
                     input_units=tuple(data["input_units"]),
                     output_units=tuple(data["output_units"]))


def _limits_from(data: dict, nu: int):
    """(coil, limits, pd, dfilter) of a design.json object: each None where absent."""
    coil = pd = dfilter = limits = None
    if "Ku" in data:
        coil = CoilMap(Ku=_arr(data, "Ku"), i0=_arr(data, "i0"), i_max=float(data["i_max"]),
                       i_min=None if data["i_min"] is None else float(data["i_min"]))
    if "pd" in data:
        p = data["pd"]
        pd = PDGains(Kp=np.array(p["Kp"], float), Kd=np.array(p["Kd"], float),
                     tau_inv=np.array(p["tau_inv"], float), coupling=float(p["dropped_coupling"]))
    if "dfilter_a" in data:
        dfilter = DerivativeFilter(a=_arr(data, "dfilter_a"), Ts=float(data["Ts"]))
    if "limits" in data:
        lm = data["limits"]
        limits = InputLimits(A=np.array(lm["A"], float).reshape(-1, nu),
                             up=np.array(lm["up"], float), lo=_opt_arr(lm["lo"]),
                             u_min=_opt_arr(lm["u_min"]), u_max=_opt_arr(lm["u_max"]))
    return coil, limits, pd, dfilter


def record_from_dict(data: dict) -> DesignRecord:
    """Rebuild a :class:`DesignRecord` from the JSON object of :func:`record_to_dict`."""
    if data.get("format") != FORMAT:
        raise DesignError("design.json", f"layout {data.get('format')!r} is not {FORMAT}: "
                                         "regenerate the folder with this version")
    model, aug, sync = _model_from(data)
    nx, nu = model.nx, model.nu
    options = DesignOptions.of(**data["options"], **{k: data[k] for k in TOP_LEVEL_OPTIONS})
    est = Estimator(L=_arr(data, "L"), Lc=_arr(data, "Lc"), Pcov=_arr(data, "Pcov"),
                    W=_arr(data, "W"), V=_arr(data, "V"), rho=float(options.estimation.rho),
                    form=options.estimation.estimator,
                    spectral_radius=float(data["estimator_spectral_radius"]))
    targets = TargetSelector(T=_arr(data, "target"), Hsel=_arr(data, "Hsel"), nx=nx, nu=nu)
    coil, limits, pd, dfilter = _limits_from(data, nu)
    return DesignRecord(name=data["name"], info=_info_from(data),
                        options=options,
                        overrides=dict(data["overrides"]), model=model, f0=_arr(data, "f0"),
                        aug=aug, est=est, targets=targets, Q=_arr(data, "Q"), R=_arr(data, "R"),
                        P=_arr(data, "P"), qp=_qp_from(data, nx, nu), K=_arr(data, "K"), pd=pd,
                        dfilter=dfilter, coil=coil, limits=limits,
                        y_scale=_arr(data, "y_scale"), y_range=_opt_arr(data["y_range"]),
                        closed_loop_radius=float(data["closed_loop_spectral_radius"]),
                        sync=sync)


def load_record(folder: str) -> DesignRecord:
    """The :class:`DesignRecord` of a generated folder's design.json."""
    path = os.path.join(folder, "design.json")
    if not os.path.isfile(path):
        raise DesignError("DIR", f"{folder!r} holds no design.json: generate it first "
                                 "('cli.py generate PLANT --out DIR')")
    with open(path, encoding="utf-8") as fh:
        return DesignRecord.from_json(fh.read())


__all__ = ["DesignRecord", "FORMAT", "PlantInfo", "load_record", "record_from_dict",
           "record_to_dict"]
