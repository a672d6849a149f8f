"""The design orchestrator: plant -> linear model -> augmented model -> estimator
-> targets -> weights -> condensed QP -> :class:`DesignRecord`.

    >>> from ofmpc_gen.design import build_design
    >>> d = build_design("amb_cone", {"alpha": 0.2})
    >>> d.K.shape
    (5, 10)
"""
from __future__ import annotations

from typing import Any, Mapping, Optional

import numpy as np

from ..errors import DesignError
from ..validate import per_channel
from .augment import AugmentedModel, augment, output_disturbances
from .condense import condense, first_move_gain, loop_radius, pd_gains, previous_input_gain
from .region import default_region
from .estimator import Estimator, block_covariance, derivative_filter, disturbance_scale, kalman
from .linear import DiscreteModel, discretise, linearise, transform
from .options import DesignOptions
from .plants import get_plant
from .plants.base import PlantModel, PlantSpec
from .record import DesignRecord, PlantInfo
from .settings import resolve
from .limits import input_limits
from .synchronous import (SynchronousModel, regulator, rotating_input, rotation_gradient,
                          synchronous_pairs)
from .targets import TargetSelector, selection, target_selector
from .weights import alpha_weights, check_weights, delta_u_terminal, terminal_weight

#: The alpha rule's aggressiveness when a plant gives neither alpha nor Q and R: outputs
#: and inputs weighed alike (eq. 4.22).
DEFAULT_ALPHA = 0.5

#: The measurement noise the estimator assumes by default, as a share of each output's
#: range: the noise of the certification run (:func:`ofmpc_gen.certify.closed_loop.envelope_run`).
NOISE_SHARE = 0.01

#: Derivative-filter bandwidth 1/tau_f of the PD read-off when none is given [1/s].
DEFAULT_TAU_INV = 2500.0


def _u_scale(plant: PlantModel, o: DesignOptions, limits):
    """The alpha rule's input scale: given, else i_max - i0 (coils) or half the input span."""
    if o.weights.u_scale is not None:
        return o.weights.u_scale
    if plant.coil is not None:
        return plant.coil.i_max - float(np.max(plant.coil.i0))
    if limits is not None and limits.u_min is not None:
        return 0.5 * (limits.u_max - limits.u_min)
    raise DesignError("u_scale", "the alpha rule needs an input scale for a plant without "
                                 "coil or input limits: give u_scale, or Q and R")


def _weights(model: DiscreteModel, plant: PlantModel, o: DesignOptions, y_scale, limits):
    """(Q, R, P) from alpha (eq. 4.22) or as given."""
    if o.weights.Q is not None and o.weights.R is not None:
        Q, R = o.weights.Q, o.weights.R
    else:
        if o.weights.alpha is None and (o.weights.Q is not None or o.weights.R is not None):
            missing = "R" if o.weights.Q is not None else "Q"
            raise DesignError(missing, "give Q and R, or alpha (eq. 4.22)")
        alpha = DEFAULT_ALPHA if o.weights.alpha is None else o.weights.alpha
        Qa, Ra = alpha_weights(model, alpha, y_scale, _u_scale(plant, o, limits), o.weights.y_frac,
                               o.weights.u_frac)
        Q = Qa if o.weights.Q is None else o.weights.Q
        R = Ra if o.weights.R is None else o.weights.R
    Q, R = check_weights(model, Q, R)
    if o.formulation == "delta_u":
        return Q, R, delta_u_terminal(model, Q, R, o.weights.P)
    return Q, R, terminal_weight(model, Q, R, o.weights.P)


def _abs_input_limits(plant: PlantModel, o: DesignOptions):
    """(u_min, u_max) absolute: the options', else the plant's, else None."""
    if o.constraints.u_min is not None or o.constraints.u_max is not None:
        return o.constraints.u_min, o.constraints.u_max
    return plant.input_limits


def _scales(plant: PlantModel, o: DesignOptions, ny: int):
    """(y_scale of the alpha rule, y_range of the measurement check or None, notices):
    y_range is the option, else the plant's sensor_range, else its output_scale (with a
    notice: a size for the weights is not a sensor's range)."""
    base = plant.output_scale
    y_scale = per_channel("y_scale", o.weights.y_scale if o.weights.y_scale is not None
                          else (base if base is not None else 1.0), ny, lower=0.0,
                          lower_open=True)
    size = () if o.weights.y_scale is not None or base is not None else (
        f"y_scale: the plant declares no output_scale, so the outputs' size is taken as 1 "
        f"{_units_text(plant)}: the alpha rule's weights, the certification run's "
        f"offset (cert_offset of it) and noise (1 %) follow it, so a plant written in other "
        f"units gets another controller; give output_scale in the plant or --set "
        f"y_scale=...",)
    if o.constraints.y_range == "off":
        return y_scale, None, size
    rng = o.constraints.y_range if o.constraints.y_range is not None else plant.sensor_range
    if rng is not None or base is None:
        return y_scale, None if rng is None else per_channel("y_range", rng, ny, lower=0.0,
                                                              lower_open=True), size
    rng = per_channel("y_range", base, ny, lower=0.0, lower_open=True)
    units = plant.output_units or ("",) * ny
    text = ", ".join(f"{n} {v:.4g}{(' ' + u) if u else ''}"
                     for n, v, u in zip(plant.output_names, rng, units))
    return y_scale, rng, (
        f"y_range: the plant declares no sensor range, so the controller takes |y - y0| "
        f"beyond its output_scale ({text}) as a sensor fault and stops reading that "
        f"measurement; set y_range to the sensors' range (or y_range=off)",)


def _disturbance_model(model: DiscreteModel, o: DesignOptions, pm: PlantModel,
                       hsel: np.ndarray):
    """(augmented model, notices): the given Bd / Cd, else the plant's own disturbances,
    with output disturbances added on the controlled outputs (rows of ``hsel``) where it has
    fewer than measurements (:func:`~.augment.output_disturbances`), and a notice either
    way."""
    if o.estimation.Bd is not None or o.estimation.Cd is not None or model.nd >= model.ny:
        return augment(model, o.estimation.Bd, o.estimation.Cd), ()
    controlled = [int(np.argmax(row)) for row in hsel]
    Bd, Cd, added = output_disturbances(model, controlled)
    short = (f"Bd/Cd: the plant has {model.nd} disturbance channel(s) for {model.ny} "
             f"measurements, too few for offset-free tracking in general (the estimator "
             f"cannot explain every steady-state mismatch)")
    if Bd.shape[1] == model.ny:
        names = ", ".join(pm.output_names[i] for i in added)
        note = (f"{short}; constant output disturbances were added on {names} "
                f"(nd = {model.ny}); give Bd and Cd to choose the model yourself")
    else:
        note = (f"{short}; the controlled outputs do not take enough output disturbances "
                f"(rank test, eq. 2.4), so offset-free holds only for the plant's own "
                f"disturbances on a linear plant: give Bd and Cd with nd = {model.ny}")
    return augment(model, Bd, Cd), (note,)


def _disturbance_variances(aug: AugmentedModel, o: DesignOptions, scale: np.ndarray,
                           plant_nd: int) -> np.ndarray:
    """var_wd per constant disturbance state: the option (a scalar, or a list for the plant's
    channels or for every state), else 1 % of each one's size in the outputs' terms
    (:func:`~.estimator.disturbance_scale`) squared; output disturbances the design added
    (:func:`~.augment.output_disturbances`) take that default unless the list covers them."""
    nd, e = aug.nd_const, o.estimation
    default = (NOISE_SHARE * disturbance_scale(aug, scale)) ** 2
    if e.var_wd is None:
        return default
    if np.ndim(e.var_wd) and len(e.var_wd) == nd:
        return per_channel("var_wd", e.var_wd, nd, lower=0.0)
    given = per_channel("var_wd", e.var_wd, plant_nd if nd > plant_nd and e.Bd is None
                        and e.Cd is None else nd, lower=0.0)
    return np.concatenate([given, default[len(given):]])


def _units_text(plant: PlantModel) -> str:
    """The outputs' units for a message ("output unit" where the plant names none)."""
    units = tuple(plant.output_units or ())
    if len(set(units)) == 1 and units[0]:
        return units[0]
    return "output unit" + (f" ({', '.join(units)})" if any(units) else "")


def _estimator(aug: AugmentedModel, o: DesignOptions, scale: np.ndarray, pairs=(),
               plant_nd: Optional[int] = None) -> Estimator:
    """Kalman gains from W0/V0 or the per-channel variances (rotating states: var_ws,
    default 100 var_wd of their channels; var_wn: default the certification run's noise,
    1 % of ``scale``, the outputs' range; var_wd: default 1 % of each disturbance's size in
    the outputs' terms, :func:`~.estimator.disturbance_scale`, squared)."""
    nx, nd, ny = aug.nx, aug.nd_const, aug.Caug.shape[0]
    plant_nd = nd if plant_nd is None else plant_nd
    var_wd = _disturbance_variances(aug, o, scale, plant_nd)
    e = o.estimation
    W0 = e.W0 if e.W0 is not None else block_covariance(nx, nd, e.var_wx, var_wd)
    if aug.ns and e.W0 is None:
        if e.var_ws is not None:
            ws = per_channel("var_ws", e.var_ws, aug.ns, lower=0.0)
        else:
            wd = per_channel("var_wd", var_wd, nd, lower=0.0)
            ws = 100.0 * np.array([wd[c] for p in pairs for c in p])
        W0 = np.diag(np.concatenate([np.diag(W0), ws]))
    if e.V0 is not None:
        V0 = e.V0
    else:
        wn = (NOISE_SHARE * np.asarray(scale, float)) ** 2 if e.var_wn is None else e.var_wn
        V0 = np.diag(per_channel("var_wn", wn, ny, lower=0.0))
    return kalman(aug, W0, V0, e.rho, e.estimator)


#: The nominal unconstrained loop must contract at least this much per period.
STABILITY_MARGIN = 1e-9


def has_pd_structure(model: DiscreteModel, Ac: Optional[np.ndarray] = None) -> bool:
    """Whether the states are [y; dy/dt]: C = [I 0], one input per output and, given the
    continuous-time A in the same coordinates, the first block row of A equal to [0 I]
    (the second half of the states really are the outputs' rates; a plant whose C merely
    selects the first half of its states, such as four tank levels of which two are
    measured, has no PD read-off)."""
    ny, nx = model.ny, model.nx
    if not (nx == 2 * ny and model.nu == ny and np.allclose(
            model.C, np.hstack([np.eye(ny), np.zeros((ny, ny))]), atol=1e-12)):
        return False
    if Ac is None:
        return True
    tol = 1e-9 * max(1.0, float(np.max(np.abs(Ac))))
    kin = np.hstack([np.zeros((ny, ny)), np.eye(ny)])
    return bool(np.all(np.abs(Ac[:ny] - kin) <= tol))


def check_stabilising(model: DiscreteModel, K: np.ndarray, o: DesignOptions,
                      Kp: Optional[np.ndarray] = None) -> None:
    """Refuse a design whose unconstrained first-move law does not stabilise the model.

    With the estimator's own poles this is the whole nominal loop (separation principle):
    if A - B K (with the delta-u form's gain ``Kp`` on the previous input, the loop of
    :func:`~.condense.loop_matrix`) has an eigenvalue on or outside the unit circle the
    controller cannot work, whatever the QP does.
    """
    radius = loop_radius(model.A, model.B, K, Kp)
    if not o.check_stability or (np.isfinite(radius) and radius < 1.0 - STABILITY_MARGIN):
        return
    on_q = isinstance(o.weights.P, str) and o.weights.P.lower() == "q"
    dare = isinstance(o.weights.P, str) and o.weights.P.lower() == "dare"
    what = "A - B K" if Kp is None else "on [x; u_prev] (delta_u)"
    raise DesignError("P" if on_q else "N",
                      f"the MPC does not stabilise the plant: the unconstrained closed loop "
                      f"{what} has spectral radius {radius:.6g} >= 1; use "
                      f"{'' if dare else 'P=dare, '}a longer horizon (N = {o.N}) or more moves "
                      f"(M = {o.M}), or weigh the outputs more (larger alpha, smaller R)")


def _spec(plant: "str | PlantSpec") -> PlantSpec:
    return plant if isinstance(plant, PlantSpec) else get_plant(plant)


def _delta_u_model(model: DiscreteModel, o: DesignOptions) -> AugmentedModel:
    """The delta-u form's disturbance model (seed 2.6: Bd = B, Cd = 0, u-hat = u_prev +
    dhat), or DesignError naming the option that rules it out."""
    for key, bad, fix in (("Bd", o.estimation.Bd is not None, "drop Bd"),
                          ("Cd", o.estimation.Cd is not None, "drop Cd"),
                          ("unbalance", o.estimation.unbalance, "set unbalance=false"),
                          ("target", o.constraints.target != "exact", "set target=exact")):
        if bad:
            raise DesignError("formulation", f"delta_u lumps every mismatch into the inputs "
                                             f"(Bd = B, Cd = 0) with exact targets, so {key} "
                                             f"does not apply: {fix}, or use formulation=ofmpc")
    try:
        return augment(model, model.B)
    except DesignError as exc:
        raise DesignError("formulation", f"delta_u needs a detectable [x; u] model, at most "
                                         f"as many inputs as measurements (seed 2.6): "
                                         f"{exc.message}; use formulation=ofmpc") from None


def build_design(plant: "str | PlantSpec", overrides: Optional[Mapping[str, Any]] = None
                 ) -> DesignRecord:
    """Run the whole design pipeline for ``plant`` with ``--set``-style overrides.

    Parameters
    ----------
    plant : str or PlantSpec
        A registered name (``amb_cone``), a path to a ``.py`` file defining ``SPEC``,
        ``module:ATTR``, or a :class:`PlantSpec`.
    overrides : mapping, optional
        Plant parameters and design options by name (``cli.py design --help``), or their
        :class:`~ofmpc_gen.design.settings.ResolvedOptions` (not resolved again).

    Returns
    -------
    DesignRecord

    Raises
    ------
    DesignError
        Naming the setting that is wrong and what is allowed.
    """
    spec = _spec(plant)
    ro = resolve(spec, overrides)
    pm = spec.instantiate(ro.plant_overrides)
    lin = linearise(pm)
    model = discretise(lin, ro.options.Ts)
    o = ro.options.with_plant(pm.nu, float(np.max(np.abs(np.linalg.eigvals(model.A)))))
    delta_u = o.formulation == "delta_u"
    if pm.state_transform is not None:
        model = transform(model, pm.state_transform, pm.transformed_state_names, pm.dist_transform)
    hsel = selection(pm.output_names, o.weights.controlled, model.nu, pm.controlled)
    if delta_u:
        aug, dist_notes = _delta_u_model(model, o), ()
    else:
        aug, dist_notes = _disturbance_model(model, o, pm, hsel)
    rot = _rotating(pm, lin, o) if o.estimation.unbalance else None
    if rot is not None:
        aug_c, aug = aug, augment(model, aug.Bd, aug.Cd, rot[1], rot[2])
    y_scale, y_range, notices = _scales(pm, o, model.ny)
    est = _estimator(aug, o, y_scale if y_range is None else y_range, rot[0] if rot else (),
                     model.nd)
    lo_u, hi_u = _abs_input_limits(pm, o) or (None, None)
    limits = input_limits(np.asarray(pm.u0, float), pm.coil, lo_u, hi_u)
    Q, R, P = _weights(model, pm, o, y_scale, limits)
    sel = target_selector(model, aug_c if rot else aug, hsel, R)
    y0 = operating_output(pm)
    c = o.constraints
    qp = condense(model, Q, R, P, o.N, o.M, limits, _minus("y_min", c.y_min, y0),
                  _minus("y_max", c.y_max, y0), c.du_max, Bd=aug.Bd[:, :aug.nd_const],
                  Cd=aug.Cd[:, :aug.nd_const], delta_u=delta_u, y_horizon=c.y_horizon,
                  y_soft=c.y_soft)
    sync = None
    if rot is not None:
        sync, sel = _synchronous(model, sel, qp, aug, rot, float(pm.w0[pm.spin_input]))
    K = first_move_gain(qp)
    check_stabilising(model, K, o, previous_input_gain(qp))
    Tx = pm.state_transform
    Ac = lin.A if Tx is None else Tx @ lin.A @ np.linalg.inv(Tx)
    pd, dfilt = _pd_read_off(model, K, o, Ac)
    ref = plant if isinstance(plant, str) else spec.name
    record = DesignRecord(name=o.name, info=PlantInfo.of(pm, ref, y0), options=o,
                          overrides=dict(ro.settings), model=model, f0=lin.f0, aug=aug,
                          est=est, targets=sel, Q=Q, R=R, P=P, qp=qp, K=K, pd=pd,
                          dfilter=dfilt, coil=pm.coil, limits=limits, y_scale=y_scale,
                          y_range=y_range, sync=sync, live_plant=pm,
                          closed_loop_radius=loop_radius(model.A, model.B, K,
                                                         previous_input_gain(qp)),
                          notices=dist_notes + notices)
    _check_late(record)
    return record


def _check_late(record: DesignRecord) -> None:
    """What needs the whole record, checked at design time rather than at generate: the
    declared region (region_x / region_d / region_r) and, with target=constrained, the
    target QP (an integrator or missing limits is refused)."""
    default_region(record)
    if record.options.constraints.target == "constrained":
        record.target_qp


def _pd_read_off(model: DiscreteModel, K: np.ndarray, o: DesignOptions, Ac: np.ndarray):
    """(PD gains, derivative filter) where the states are [y; dy/dt] (no gains in the
    delta-u form), else (None, None); DesignError for the reduced observer without them."""
    if has_pd_structure(model, Ac):
        # the default bandwidth, at most the sampling rate (a slow loop's filter pole
        # exp(-2500 Ts) would underflow to 0)
        tau = o.estimation.pid_tau_inv
        tau = min(DEFAULT_TAU_INV, 1.0 / model.Ts) if tau is None else tau
        dfilt = derivative_filter(tau, model.ny, model.Ts)
        if o.formulation == "delta_u":     # its first move also acts on u_prev: no PD
            return None, dfilt
        return pd_gains(K, model, -np.log(dfilt.a) / model.Ts), dfilt
    if o.estimation.observer == "reduced":
        raise DesignError("observer", "the reduced observer needs states [y; dy/dt] with "
                                      "y the measured positions (C = [I 0], dy/dt the second "
                                      "half of the states) and one input per output; use "
                                      "observer=full")
    return None, None


def _rotating(pm: PlantModel, lin, o: DesignOptions):
    """(pairs, Bs, Rs) of ``unbalance=true`` (:mod:`.synchronous`), or DesignError naming
    the setting that rules it out."""
    c = o.constraints
    for key, bad in (("y_min", c.y_min is not None), ("y_max", c.y_max is not None),
                     ("target", c.target != "exact")):
        if bad:
            raise DesignError("unbalance", f"unbalance rejection is built for input and rate "
                                           f"limits and exact targets; drop {key}")
    pairs = synchronous_pairs(pm.dist_names, pm.synchronous)
    omega = float(pm.w0[pm.spin_input])
    if not abs(omega) * o.Ts > 1e-6:
        raise DesignError("unbalance", f"the design's spin speed is {omega:g} rad/s: nothing "
                                       "rotates; design at the running speed (--set omega=...) "
                                       "or schedule over it (--schedule omega)")
    Bs, Rs = rotating_input(lin.A, lin.Bd, pairs, omega, o.Ts, pm.state_transform)
    return pairs, Bs, Rs


def _synchronous(model: DiscreteModel, sel: TargetSelector, qp, aug: AugmentedModel, rot,
                 omega: float):
    """The rotating states' targets inserted into the target map, and their QP term."""
    pairs, Bs, Rs = rot
    Pi, Gamma = regulator(model.A, model.B, model.C, sel.Hsel, Bs, Rs)
    nd = aug.nd_const
    T = np.hstack([sel.T[:, :nd], np.vstack([Pi, Gamma]), sel.T[:, nd:]])
    sel = TargetSelector(T=T, Hsel=sel.Hsel, nx=sel.nx, nu=sel.nu)
    sync = SynchronousModel(pairs=pairs, omega=omega, Bs=Bs, Rs=Rs, Pi=Pi, Gamma=Gamma,
                            Gs=rotation_gradient(qp.H, Gamma, Rs, qp.M))
    return sync, sel


def operating_output(plant: PlantModel) -> np.ndarray:
    """y0 = h(x0): the output at the operating point (the controller works in deviations)."""
    return np.array(plant.h_function()(plant.x0), dtype=float).reshape(-1)


def _minus(field: str, bound, y0):
    """An absolute output bound as a deviation from y0 (None stays None)."""
    if bound is None:
        return None
    return per_channel(field, bound, y0.size) - y0


__all__ = ["DEFAULT_TAU_INV", "build_design"]
