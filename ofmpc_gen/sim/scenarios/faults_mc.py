"""Monte Carlo of plant-model mismatch (seed section 1.3: a 10 % gap uncertainty
moves k_s within +-30 % and k_i within +-20 %).

Each draw takes ratios ri = k_i'/k_i in 1 +- ki_pct / 100 and rs = k_s'/k_s in
1 +- ks_pct / 100 (uniform, seeded) and builds a plant with them: the linearised
factors scale as k_i ~ K i0 / g0^2 and k_s ~ K i0^2 / g0^3, so force_scale a and air
gap c g0 give ri = a / c^2, rs = a / c^3, i.e. c = ri / rs and a = ri c^2 (checked with
``model.linearise`` in tests/test_scenarios_faults.py).  The controller stays the
nominal design.  Every draw starts from the same levitated snapshot (weight estimated on
the nominal plant), then runs ``draw_s`` on the mismatched plant with a radial impact
(F_r_N for 1 ms at impact_s) on x.

Per draw (``draw_s``, short: stability and the impact transient): touchdown, the closed
loop's linear spectral radius (mismatched ZOH model + the controller's linear part,
scenarios.sensitivity.loop), max deviation, overshoot of x1 (largest excursion opposite
to the impact's peak, % of the peak).  Failure modes: 'touchdown', 'unstable' (radius
>= 1 without touchdown within draw_s).
Zero offset needs long runs (the weight mismatch k_i' != k_i is re-estimated with the
slow disturbance mode of the Table 4.3 estimator, time constant about 0.25 s): the four
corners of the (k_i, k_s) box and the first ``n_long`` draws also run ``long_s``; a
long run has zero offset when |mean position| over its last 50 ms is below offset_um
(failure mode 'offset').
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np

from ...errors import DesignError
from ...design.linear import discretise, linearise, transform
from ...workers import parallel_map
from .result import Claim, ScenarioResult
from .common import figure, positive, progress, savefig
from .faults_loop import Bench, fault_plant, impact

MC_PARAMS = {"n_draws": 200, "seed": 6, "ki_pct": 20.0, "ks_pct": 30.0, "draw_s": 0.06,
             "long_s": 1.2, "n_long": 2, "pre_s": 1.0, "F_r_N": 30.0, "impact_s": 0.01,
             "noise_um": 5.0, "backup_um": 200.0, "offset_um": 2.0, "ok_um": 1e9}


def mismatch_params(base_params: dict, ri: float, rs: float) -> dict:
    """Plant parameters giving k_i' = ri k_i and k_s' = rs k_s (force_scale and g0)."""
    c = ri / rs
    a = ri * c * c
    return dict(base_params, force_scale=base_params.get("force_scale", 1.0) * a,
                g0=base_params["g0"] * c)


def draws(n: int, seed: int, ki_pct: float, ks_pct: float) -> np.ndarray:
    """``n`` seeded (k_i ratio, k_s ratio) pairs, uniform in +-ki_pct and +-ks_pct."""
    rng = np.random.default_rng(seed)
    return np.column_stack([1 + rng.uniform(-ki_pct, ki_pct, n) / 100,
                            1 + rng.uniform(-ks_pct, ks_pct, n) / 100])


def linear_radius(d, ri: float, rs: float, lin=None) -> float:
    """Spectral radius of the linear loop: the controller with the nominal plant's
    linearisation with k_i scaled by ri and k_s by rs (what mismatch_params gives,
    tests/test_scenarios_faults.py), ZOH, sensor coordinates."""
    from .sensitivity import loop, spectral_radius
    p = d.plant
    lin = linearise(p) if lin is None else lin
    A, B = lin.A.copy(), lin.B.copy()
    A[5:10, :5] *= rs
    B[5:10] *= ri
    dm = discretise(dataclasses.replace(lin, A=A, B=B), d.Ts)
    dm = transform(dm, p.state_transform, p.transformed_state_names, p.dist_transform)
    return spectral_radius(loop(d, model=dm))


def _overshoot(r, t_imp, Ts) -> float:
    x1 = r.pos[:, 1] - r.pos[0, 1]
    k0 = int(round(t_imp / Ts))
    if len(x1) <= k0 + 1:
        return float("nan")
    seg = x1[k0:]
    kp = int(np.argmax(np.abs(seg)))
    peak = seg[kp]
    opposite = -np.sign(peak) * seg[kp:]
    return float(max(0.0, opposite.max()) / abs(peak) * 100) if peak != 0 else 0.0


def _one_draw(b, ri, rs, par, dist, dur):
    radius = linear_radius(b.d, ri, rs, b.lin)
    mp = mismatch_params(b.d.plant.params, ri, rs)
    w = np.array([b.d.plant.params["omega"], b.d.plant.params["i0"],
                  mp["force_scale"] / b.d.plant.params["force_scale"],
                  mp["g0"] / b.d.plant.params["g0"]])
    m = b.case(f"ri {ri:.3f} rs {rs:.3f}", dur, b.mc_plant, dist=dist, sched=lambda t: w)
    r = b.runs.pop()[1]
    m.update(ri=float(ri), rs=float(rs), radius=radius,
             overshoot_pct=_overshoot(r, par["impact_s"], b.d.Ts),
             coils_ok=bool(r.coils.min() >= b.d.coil.i_min - 1e-9
                           and r.coils.max() <= b.d.coil.i_max + 1e-9))
    m["stable"] = bool(not m["touchdown"] and radius < 1.0)
    m["zero_offset"] = bool(m["stable"] and m["final_offset_um"] < par["offset_um"])
    m["mode"] = "touchdown" if m["touchdown"] else "unstable" if not m["stable"] else ""
    return m


#: Draws per worker below which the Monte Carlo stays in one process.
MIN_DRAWS_PER_WORKER = 25
_BENCHES: dict = {}     # per process: the bench of the last Monte Carlo spec (see _bench)


def _spec(par, ov, c_dir, quick) -> str:
    """The Monte Carlo's settings as canonical JSON: the key of its bench in every worker."""
    return json.dumps({"par": par, "ov": ov, "c_dir": c_dir, "quick": bool(quick)},
                      sort_keys=True, default=lambda o: np.asarray(o).tolist())


def _bench(spec: str) -> Bench:
    """The levitated bench of ``spec``, built once per process (a pure function of it)."""
    if spec not in _BENCHES:
        s = json.loads(spec)
        b = Bench("fault-mismatch-mc", s["par"], s["ov"], s["c_dir"], s["quick"])
        b.verbose = False
        b.mc_plant, b.lin = fault_plant(b.d.plant, mismatch=True), linearise(b.d.plant)
        _BENCHES.clear()
        _BENCHES[spec] = b
    return _BENCHES[spec]


def _draw_job(pair, spec: str) -> dict:
    """One short draw (the k_i and k_s ratios ``pair``) on the bench of ``spec``."""
    b = _bench(spec)
    par = b.par
    return _one_draw(b, float(pair[0]), float(pair[1]), par,
                     impact(par["F_r_N"], par["impact_s"]), par["draw_s"])


def run_draws(pairs, par, ov, c_dir=None, quick: bool = False) -> list:
    """The short draws of ``pairs`` [(k_i ratio, k_s ratio)], on the engine of
    :func:`ofmpc_gen.workers.parallel_map` (the same metrics on every engine).

    Parameters
    ----------
    pairs : (n, 2) array
        The draws (:func:`draws`).
    par : dict
        The scenario's parameters (MC_PARAMS with ``draw_s`` already shortened by quick).
    ov : dict
        Design options and plant parameters.
    c_dir : str, optional
        Compiled controller folder (``--c``).
    quick : bool
        Shortened levitation.

    Returns
    -------
    list of dict
        Per draw: the fault-case metrics plus ri, rs, radius, overshoot_pct, stable, mode.
    """
    spec = _spec(par, ov, c_dir, quick)
    return parallel_map(_draw_job, [tuple(map(float, p)) for p in pairs], spec,
                        min_chunk=MIN_DRAWS_PER_WORKER, desc="fault-mismatch-mc draws")


def _long_runs(b, par, dist, quick, pairs):
    corners = [(1 + sk * par["ki_pct"] / 100, 1 + ss * par["ks_pct"] / 100)
               for sk in (-1, 1) for ss in (-1, 1)]
    dur = positive("long_s", par["long_s"], "fault-mismatch-mc") * (0.5 if quick else 1.0)
    out = []
    for ri, rs in corners + [tuple(p) for p in pairs[:int(par["n_long"])]]:
        m = _one_draw(b, ri, rs, par, dist, dur)
        if m["stable"] and not m["zero_offset"]:
            m["mode"] = "offset"
        out.append(m)
    return out


def _summary(cases, longs, par, b) -> dict:
    n = len(cases)
    fails = [c for c in cases + longs if c["mode"]]
    stable = [c for c in cases if c["stable"]]
    return {
        "n_draws": n, "stability_fraction": sum(c["stable"] for c in cases) / n,
        "worst_overshoot_pct": max((c["overshoot_pct"] for c in stable), default=float("nan")),
        "worst_max_dev_um": max((c["max_dev_um"] for c in stable), default=float("nan")),
        "max_radius": max(c["radius"] for c in cases), "n_failed": len(fails),
        "failed_ki_ratio": [c["ri"] for c in fails], "failed_ks_ratio": [c["rs"] for c in fails],
        "failed_mode": [c["mode"] for c in fails],
        "coil_cmd_min_A": min(c["coil_cmd_min_A"] for c in cases + longs),
        "coil_cmd_max_A": max(c["coil_cmd_max_A"] for c in cases + longs),
        "coils_inside_limits": all(c["coils_ok"] for c in cases + longs),
        "statuses_seen": sorted({s for c in cases + longs for s in c["statuses_seen"]}),
        "draw_s": par["draw_s"], "c_controller_cases": b.c_cases,
        "n_long": len(longs), "long_s": longs[0]["t_end_s"] if longs else 0.0,
        "zero_offset_fraction": sum(c["zero_offset"] for c in longs) / max(1, len(longs)),
        "long_ki_ratio": [c["ri"] for c in longs], "long_ks_ratio": [c["rs"] for c in longs],
        "long_final_offset_um": [c["final_offset_um"] for c in longs],
        "long_failed_mode": [c["mode"] for c in longs],
        "long_stable": [c["stable"] for c in longs],
    }


def mc_scenario(par, ov, c_dir, quick) -> ScenarioResult:
    """Monte Carlo of force-constant and stiffness mismatch: stability fraction and worst
    deviation over seeded draws."""
    name = "fault-mismatch-mc"
    n = int(par["n_draws"])
    if n < 1:
        raise DesignError("n_draws", f"scenario {name}: must be >= 1, got {n}")
    par = dict(par, draw_s=positive("draw_s", par["draw_s"], name) * (0.5 if quick else 1.0))
    for k in ("ki_pct", "ks_pct"):
        if not 0 <= par[k] < 100:
            raise DesignError(k, f"scenario {name}: must be in [0, 100), got {par[k]!r}")
    _BENCHES.clear()            # a fresh bench (a rebuilt --c folder), inherited by forks
    b = _bench(_spec(par, ov, c_dir, quick))
    dist = impact(par["F_r_N"], par["impact_s"])
    pairs = draws(n, int(par["seed"]), par["ki_pct"], par["ks_pct"])
    progress(name, f"{n} draws")
    cases = run_draws(pairs, par, ov, c_dir, quick)
    progress(name, "long runs: the four corners of the box and the first n_long draws")
    m = _summary(cases, _long_runs(b, par, dist, quick, pairs), par, b)
    claims = [Claim("mismatch: coil limits", "the controller never commands coil currents outside [0, i_max]",
                    f"[{m['coil_cmd_min_A']:.3g}, {m['coil_cmd_max_A']:.4g}] A over {n} draws",
                    m["coils_inside_limits"]),
              Claim("seed sec. 1.3", "robust to k_s +-30 %, k_i +-20 %",
                    f"stable {m['stability_fraction'] * 100:.1f} % of {n} draws; zero offset in "
                    f"{m['zero_offset_fraction'] * 100:.0f} % of {m['n_long']} long runs",
                    m["stability_fraction"] == 1.0)]

    def plot(out):
        fig, ax = figure(1, 2, w=9, h=3.2)
        ok = np.array([not c["mode"] for c in cases])
        ri, rs = np.array([c["ri"] for c in cases]), np.array([c["rs"] for c in cases])
        ax[0, 0].scatter(ri[ok], rs[ok], s=8, label="ok")
        ax[0, 0].scatter(ri[~ok], rs[~ok], s=14, c="r", marker="x", label="failed")
        ax[0, 0].set_xlabel("k_i ratio")
        ax[0, 0].set_ylabel("k_s ratio")
        ax[0, 0].legend(fontsize=7)
        ax[0, 1].scatter(rs, [c["overshoot_pct"] for c in cases], s=8)
        ax[0, 1].set_xlabel("k_s ratio")
        ax[0, 1].set_ylabel("x1 overshoot [%]")
        return [savefig(fig, out, f"{name}.png")]
    return ScenarioResult(name, m, claims, plot)


SCENARIOS = {"fault-mismatch-mc": (mc_scenario, MC_PARAMS)}
