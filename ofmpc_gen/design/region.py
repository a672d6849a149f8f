"""What a design can meet: the actuators' static reach, the outputs' physical size and the
declared region of the certificate.

The region is the set of controller states a certificate speaks for: boxes of the state
estimate xhat (design coordinates, deviations from the operating point), of the disturbance
estimate dhat and of the reference r (controlled outputs, deviations).  Every QP the
controller meets is then min 1/2 z'Hz + g(theta)'z, G z <= h, with g affine in
theta = [xhat; dhat; r] (:func:`gradient_map`).  Where the QP depends on the previous input
u_prev (rate limits ``du_max``: rows centred on it; the delta-u form: g holds it) theta also
holds u_prev, over the input limits' box; with rate rows the QP's instance is
p = [g; u_prev] = P theta (:func:`parameter_map`).  By default the region follows from the plant
(:func:`default_region`): measured positions over their physical range, their rates over the
range times the fastest open-loop rate (states [y; dy/dt]; other unmeasured states over the
nominal loop's reach), the disturbances up to what the actuators can hold,
references over a quarter of the range; the ``region_x``, ``region_d``, ``region_r``
options override each part.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import Tuple

import numpy as np

from ..errors import DesignError
from ..validate import per_channel
from .limits import input_reach, qp_units
from .record import DesignRecord


def disturbance_reach(design: DesignRecord, estimated: bool = False) -> np.ndarray:
    """Per disturbance channel, the constant disturbance whose input target just reaches a
    coil limit (the actuator's static reach on that channel): the plant's channels, or with
    ``estimated`` every constant disturbance state of the estimate (the plant's, then any
    the design added, :func:`~.augment.output_disturbances`)."""
    nx = design.model.nx
    n = design.aug.nd_const if estimated else design.model.nd
    Tu = design.targets.T[nx:, :n]                          # ut = Tu d (r = 0)
    Gu, hu = design.limits.rows
    use = np.abs(Gu @ Tu)                                   # coil current per unit d_j
    reach = np.array([np.min(hu[use[:, j] > 0] / use[use[:, j] > 0, j], initial=np.inf)
                      for j in range(Tu.shape[1])])
    # an added output disturbance: at most its output's range (on an output that is only
    # measured no input answers it, and the reach is unbounded)
    scale = run_scale(design)
    for j in range(design.model.nd, n):
        i = int(np.argmax(np.abs(design.aug.Cd[:, j])))
        reach[j] = min(reach[j], float(scale[i]))
    return reach


def run_scale(design: DesignRecord) -> np.ndarray:
    """The outputs' size the run is drawn on: y_range, else the alpha rule's y_scale."""
    return design.y_range if design.y_range is not None else design.y_scale


@dataclass(frozen=True, eq=False)
class Region:
    """Half-widths of the boxes |xhat| <= x, |dhat| <= d, |r| <= r (deviations).

    Attributes
    ----------
    x : (nx,) array
        State estimate, design coordinates [their units].
    d : (nd,) array
        Disturbance estimate [disturbance units].
    r : (nr,) array
        Reference of the controlled outputs [output units].
    source : dict
        How each part was set ("derived: ..." or "given").
    u : (nu,) array
        Previous input, rate-limited designs only (empty otherwise) [input units]; draws
        are kept inside the input limits, not only the box.
    """

    x: np.ndarray
    d: np.ndarray
    r: np.ndarray
    source: dict
    u: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def half_widths(self) -> np.ndarray:
        """[x; d; r; u]: the box of theta."""
        return np.concatenate([self.x, self.d, self.r, self.u])

    def to_dict(self) -> dict:
        """The region for certificate.json."""
        out = {"xhat": self.x.tolist(), "dhat": self.d.tolist(), "r": self.r.tolist(),
               "source": dict(self.source)}
        if self.u.size:
            out["u_prev"] = self.u.tolist()
        return out


def _state_box(d: DesignRecord, scale: np.ndarray) -> Tuple[np.ndarray, str]:
    """Measured states over the range; the others, where the states are [y; dy/dt], over the
    range times the fastest rate, else over what the nominal loop reaches
    (:func:`_loop_reach`)."""
    m = d.model
    C = m.C
    box = np.full(m.nx, np.nan)
    for i in range(C.shape[0]):
        nz = np.nonzero(np.abs(C[i]) > 1e-9 * np.max(np.abs(C[i])))[0]
        if nz.size == 1:
            box[nz[0]] = scale[i] / abs(C[i, nz[0]])
    how = "measured states over y_range"
    if np.all(np.isnan(box)):       # no output reads one state alone (modal coordinates)
        box = _seen_states(C, scale)
        how = "the states the outputs see over the least-squares reading of y_range"
    if d.dfilter is None and np.any(np.isnan(box)):   # not [y; dy/dt]: the loop's own reach
        reach = _loop_reach(d, scale)
        fill = np.isnan(box) & (reach > 0)
        box[fill] = reach[fill]
        if not np.any(np.isnan(box)):
            return box, (f"derived: {how}, the others over the nominal loop's reach from "
                         "offsets of y_range and disturbance steps at the static reach")
        how += ", others over the nominal loop's reach"
    rate = float(np.max(np.abs(np.log(np.abs(np.linalg.eigvals(m.A)) + 1e-300)))) / m.Ts
    rate = max(rate, 1.0 / (m.Ts * 1000.0))
    pos = box[~np.isnan(box)]
    fill = (float(np.max(pos)) if pos.size else float(np.max(scale))) * rate
    box[np.isnan(box)] = fill
    return box, (f"derived: {how}, the others over that x the fastest open-loop rate "
                 f"{rate:.4g} 1/s")


#: Periods of the nominal loop's responses :func:`_loop_reach` follows (a stable loop
#: has settled long before; each response stops once it has decayed to 1e-6 of its peak).
REACH_PERIODS = 4000


def _loop_reach(d: DesignRecord, scale: np.ndarray) -> np.ndarray:
    """Per state, the largest |xhat_j| of the nominal unconstrained loop on the model (the
    design's estimator, targets and first-move gain; the estimate starting at zero, as in
    the certification run) over the box of initial output offsets (each output up to its
    range, any combination: the sum of the responses' magnitudes to each one's
    least-squares state) and over the disturbances (each channel's constant step or
    2-period pulse at its static reach, all channels together): what the closed loop's
    estimate reaches from the operating envelope, in each state's own units (a plant in
    other units gets the same region, scaled)."""
    m, aug = d.model, d.aug
    nx, nxa = m.nx, aug.Aaug.shape[0]
    K = d.K[:, :nx]
    Tx, Tu = d.targets.T[:nx, :aug.nd], d.targets.T[nx:, :aug.nd]
    Ku = np.hstack([-K, Tu + K @ Tx])       # u = ut - K (xh - xt), [xt; ut] = T [dhat; 0]
    L = d.est.L
    # [x; xa]+ = [[A, B Ku], [L C, Aaug + Baug Ku - L Caug]] [x; xa] + [Bd; 0] d
    Z = np.block([[m.A, m.B @ Ku], [L @ m.C, aug.Aaug + aug.Baug @ Ku - L @ aug.Caug]])
    n = nx + nxa
    offsets = np.array([np.concatenate([np.linalg.lstsq(m.C, s * e, rcond=None)[0],
                                        np.zeros(nxa)]) for s, e in zip(scale, np.eye(m.ny))])
    reach_d = disturbance_reach(d)          # the plant's channels, as the run's pulses
    chans = [j for j in range(m.nd) if np.isfinite(reach_d[j]) and reach_d[j] > 0]
    push = np.zeros((len(chans), n))
    for row, j in enumerate(chans):
        push[row, :nx] = m.Bd[:, j] * reach_d[j]
    steps, pulses = np.zeros_like(push), push @ Z.T + push
    peak_o, peak_d = np.zeros(nx), np.zeros(nx)
    for _ in range(REACH_PERIODS):
        offsets = offsets @ Z.T
        steps = steps @ Z.T + push
        pulses = pulses @ Z.T
        peak_o = np.maximum(peak_o, np.sum(np.abs(offsets[:, nx:2 * nx]), axis=0))
        peak_d = np.maximum(peak_d, np.sum(np.maximum(np.abs(steps[:, nx:2 * nx]),
                                                      np.abs(pulses[:, nx:2 * nx])), axis=0))
    return np.maximum(peak_o, peak_d)


def _seen_states(C: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Per state, the largest |x_i| of the least-squares state x = pinv(C) y over the outputs'
    box |y| <= scale (states that C does not see: NaN).  For a rotor in modal coordinates
    read by sensors at two planes this bounds the rigid and bending coordinates at the
    air-gap scale instead of the range times a rate."""
    P = np.linalg.pinv(C)
    seen = np.abs(np.diag(P @ C)) > 1e-6
    box = np.abs(P) @ np.asarray(scale, float)
    return np.where(seen & (box > 0), box, np.nan)


def default_region(d: DesignRecord) -> Region:
    """The region a design's certificate covers (module docstring), options applied."""
    o, scale = d.options, run_scale(d)
    Hsel = d.targets.Hsel
    src = {}
    if o.certification.region_x is not None:
        x = per_channel("region_x", o.certification.region_x, d.model.nx, lower=0.0)
        src["xhat"] = "given"
    else:
        x, src["xhat"] = _state_box(d, scale)
    if o.certification.region_d is not None:
        dd, src["dhat"] = per_channel("region_d", o.certification.region_d, d.aug.nd_const,
                                      lower=0.0), "given"
    else:
        dd, src["dhat"] = disturbance_reach(d, estimated=True), \
            "derived: the actuators' static reach"
    if d.sync is not None:   # the rotating states: up to their channels' box
        dd = np.concatenate([dd, [dd[c] for p in d.sync.pairs for c in p]])
        src["dhat"] += "; the rotating unbalance states as their channels"
    if o.certification.region_r is not None:
        r = per_channel("region_r", o.certification.region_r, Hsel.shape[0], lower=0.0)
        src["r"] = "given"
    else:
        r, src["r"] = 0.25 * (Hsel @ scale), "derived: a quarter of the controlled outputs' range"
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(dd))):
        raise DesignError("region_x", "the derived region is not finite: give region_x and "
                                      "region_d")
    u = np.zeros(0)
    if d.uses_u_prev:
        u, src["u_prev"] = input_box(d), "derived: the input limits (draws kept inside them)"
    return Region(x=x, d=dd, r=r, source=src, u=u)


def input_box(d: DesignRecord) -> np.ndarray:
    """Per input, the largest |u_i| (deviation) the input limits allow."""
    return input_reach(*d.limits.rows)


def qp_input_scale(d: DesignRecord) -> np.ndarray:
    """Per input, the power of two s_i in which the generated QP measures it (the QP's
    z_i = u_i / s_i, u_i the input as a deviation, :class:`~ofmpc_gen.codegen.qp.QpSolverSpec`):
    :func:`~.limits.qp_units` of its size (:func:`input_box`).

    s_i is 1 for an input whose size is within :data:`~.limits.QP_UNIT_BAND` of 1 (every
    built-in plant: amperes), else that size rounded to a power of two: in the QP every
    input is then of size 1/4 to 4, whatever its unit (a heater in W, kW or MW beside a
    valve opening, a force in N or kN), which the QP's conditioning, the float solver and
    its tolerances (in the QP's units) need.  Powers of two make the scaling exact in
    both precisions."""
    if d not in _QP_SCALES:      # the record is frozen: its LPs once
        _QP_SCALES[d] = np.ones(d.model.nu) if d.limits is None else qp_units(input_box(d))
    return _QP_SCALES[d].copy()


#: qp_input_scale of every record asked for (its input_box runs 2 LPs per input).
_QP_SCALES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def qp_unit_text(d: DesignRecord) -> str:
    """The unit of the QP's figures (the certificate's errors and tolerances): the inputs'
    own where they keep it, ``x128 N`` where every input is measured in one scaled unit,
    else "QP units" (each input in units of its :func:`qp_input_scale`)."""
    s = qp_input_scale(d)
    unit = d.info.input_unit()
    if np.all(s == 1.0):
        return unit
    if np.all(s == s[0]) and unit != "input units":
        return f"x{s[0]:g} {unit}"
    return "QP units"


def parameter_map(d: DesignRecord) -> np.ndarray:
    """P with instance p = P theta = [g; u_prev; f] over theta = [xhat; dhat; r (; u_prev)]
    (p in the QP's units, theta in the design's):
    Gt (:func:`gradient_map`), with a rate limit the rows [0, I] (u_prev), with output rows
    the free responses f = Fx xhat + Fd dhat + Fu ut (:func:`free_response_rows`)."""
    Gt, Ut = gradient_map(d)
    rows = [Gt]
    nu = d.model.nu
    if d.options.constraints.du_max is not None:     # u_prev in the QP's units
        rows.append(np.hstack([np.zeros((nu, Gt.shape[1] - nu)),
                               np.diag(1.0 / qp_input_scale(d))]))
    if d.qp.y_rows != (0, 0):
        rows.append(free_response_rows(d, Ut))
    return np.vstack(rows)


def free_response_rows(d: DesignRecord, Ut: np.ndarray) -> np.ndarray:
    """The output rows' free responses f as a map of the region's theta (ut = Ut theta)."""
    F = d.qp.free_response_map(d.model.ny)
    nx, nu, nd = d.model.nx, d.model.nu, d.aug.nd
    out = np.zeros((F.shape[0], Ut.shape[1]))
    out[:, :nx + nd] = F[:, :nx + nd]
    return out + F[:, nx + nd:nx + nd + nu] @ Ut


def gradient_map(d: DesignRecord) -> Tuple[np.ndarray, np.ndarray]:
    """(Gt, Ut) with g = Gt theta and u_t = Ut theta for theta = [xhat; dhat; r], and
    u_prev last where the QP depends on it (:attr:`DesignRecord.uses_u_prev`); g in the
    QP's units (the design's g times s_i on input i's entries, :func:`qp_input_scale`),
    theta and u_t in the design's.

    g = F'(xhat - xt) - H [ut; ...; ut] (+ Gs s; + Gp (u_prev - ut) in the delta-u form),
    [xt; ut] = T [dhat; r]; dhat holds every disturbance state (the rotating ones of
    unbalance rejection last).
    """
    nx, nu, nd = d.model.nx, d.model.nu, d.aug.nd
    nr = d.targets.Hsel.shape[0]
    T = d.targets.T
    Xt = np.hstack([np.zeros((nx, nx)), T[:nx]])              # xt = Xt theta
    Ut = np.hstack([np.zeros((nu, nx)), T[nx:]])              # ut = Ut theta
    Hu = d.qp.H @ np.kron(np.ones((d.M, 1)), np.eye(nu))
    Gt = d.qp.F.T @ (np.hstack([np.eye(nx), np.zeros((nx, nd + nr))]) - Xt) - Hu @ Ut
    if d.sync is not None:
        Gt[:, nx + nd - d.sync.ns:nx + nd] += d.sync.Gs
    if d.qp.Gp is not None:
        Gt = Gt - d.qp.Gp @ Ut
    if d.uses_u_prev:
        Gt = np.hstack([Gt, np.zeros((Gt.shape[0], nu)) if d.qp.Gp is None else d.qp.Gp])
        Ut = np.hstack([Ut, np.zeros((nu, nu))])
    return np.tile(qp_input_scale(d), d.M)[:, None] * Gt, Ut


__all__ = ["Region", "default_region", "disturbance_reach", "gradient_map", "input_box",
           "free_response_rows", "parameter_map", "qp_input_scale", "qp_unit_text", "run_scale"]
