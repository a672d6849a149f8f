"""The delta-u formulation (seed section 2.6): designed by build_design, generated in C."""
import os

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from conftest import CARTPOLE
from ofmpc_gen.design.build import build_design
from ofmpc_gen.design.condense import previous_input_gain
from ofmpc_gen.design.reference import ExactQP
from ofmpc_gen.design.plants import get_plant
from ofmpc_gen.design.record import DesignRecord
from ofmpc_gen.design.reference import ReferenceController
from ofmpc_gen.design.region import default_region, gradient_map, parameter_map
from ofmpc_gen.errors import DesignError
from ofmpc_gen.sim.simulate import simulate

DU = {"formulation": "delta_u"}


class SeedDeltaU:
    """Equations (2.27) - (2.31) written out: observer on xi = [x; u-hat], QP over the moves
    dU (du_k = 0 for k >= M), cost sum_{k=1..N} |y_k - r|^2_Qy + sum_{k<M} |du_k|^2_R, the
    coil rows on u(t-1) + du_0 + ... + du_k.  The oracle the record-based design must equal
    (its estimator gains are the record's: the same Kalman filter in other coordinates)."""

    def __init__(self, d: DesignRecord):
        m, nu = d.model, d.model.nu
        N, M = d.N, d.M
        self.d, self.nx, self.nu = d, m.nx, nu
        A = np.block([[m.A, m.B], [np.zeros((nu, m.nx)), np.eye(nu)]])
        B = np.vstack([m.B, np.eye(nu)])
        C = np.hstack([m.C, np.zeros((m.ny, nu))])
        P = [np.eye(A.shape[0])]
        for _ in range(N):
            P.append(A @ P[-1])
        self.Sxi = np.vstack([C @ P[k] for k in range(1, N + 1)])
        self.Sdu = np.zeros((m.ny * N, nu * M))
        for k in range(1, N + 1):
            for j in range(min(k, M)):
                self.Sdu[(k - 1) * m.ny:k * m.ny, j * nu:(j + 1) * nu] = C @ P[k - 1 - j] @ B
        Qy = np.linalg.pinv(m.C.T) @ d.Q @ np.linalg.pinv(m.C)     # Q = C' Qy C
        self.Qbar = np.kron(np.eye(N), Qy)
        H = self.Sdu.T @ self.Qbar @ self.Sdu + np.kron(np.eye(M), d.R)
        Gu, hu = d.limits.rows
        self.G = np.kron(np.tril(np.ones((M, M))), Gu)
        self.h0, self.Ec = np.tile(hu, M), np.tile(Gu, (M, 1))
        self.qp = ExactQP(0.5 * (H + H.T), self.G)
        self.xa = np.zeros(m.nx + nu)       # [x; d]: u-hat = u_prev + d
        self.u_prev = np.zeros(nu)

    def step(self, y, r):
        d = self.d
        meas = d.est.measure(d.aug, self.xa, np.asarray(y, float))
        xi = np.concatenate([meas.xa_now[:self.nx], meas.xa_now[self.nx:] + self.u_prev])
        g = self.Sdu.T @ self.Qbar @ (self.Sxi @ xi - np.tile(r, d.N))
        du = self.qp.solve(g, self.h0 - self.Ec @ self.u_prev).z[:self.nu]
        u = self.u_prev + du                                   # (2.31)
        self.xa = d.est.update(d.aug, self.xa, meas, u)
        self.u_prev = u
        return u


@pytest.mark.parametrize("plant,opts", [("amb_1dof", {"N": 30, "M": 5, "alpha": 0.3, "P": "Q"}),
                                        ("amb_cone", {"N": 30, "M": 3, "alpha": 0.3, "P": "Q"})])
def test_the_record_is_the_seeds_delta_u_controller(plant, opts):
    d = build_design(plant, {**DU, **opts})
    seed, ours = SeedDeltaU(d), ReferenceController(d)
    rng = np.random.default_rng(3)
    ny, big = d.model.ny, 0.0
    for k in range(400):       # measurements that drive the coils onto their limits
        y = 2e-4 * np.sin(0.05 * k) * np.ones(ny) + 3e-5 * rng.standard_normal(ny)
        r = 5e-5 * np.ones(ny) if k > 200 else np.zeros(ny)
        u_seed, (u_ours, _) = seed.step(y, r), ours.step(y, r)
        big = max(big, float(np.max(np.abs(u_seed))))
        np.testing.assert_allclose(u_ours, u_seed, rtol=0, atol=1e-9 * max(1.0, big))
    assert big > 0.5        # the limits were reached (coil rows active)


def test_dare_terminal_weight_gives_the_lqr_gain_of_the_delta_u_model():
    d = build_design("amb_1dof", {**DU, "N": 12, "M": 12, "P": "dare"})
    m, nu = d.model, d.model.nu
    A = np.block([[m.A, m.B], [np.zeros((nu, m.nx)), np.eye(nu)]])
    B = np.vstack([m.B, np.eye(nu)])
    Q = np.block([[d.Q, np.zeros((m.nx, nu))], [np.zeros((nu, m.nx + nu))]])
    X = solve_discrete_are(A, B, Q, d.R)
    Kxi = np.linalg.solve(d.R + B.T @ X @ B, B.T @ X @ A)   # du = -Kxi [x - xt; u_prev - ut]
    np.testing.assert_allclose(d.K, Kxi[:, :m.nx], rtol=1e-7)
    np.testing.assert_allclose(previous_input_gain(d.qp), Kxi[:, m.nx:] - np.eye(nu),
                               rtol=1e-7, atol=1e-9)


def test_offset_free_under_bias_mismatch_and_inside_the_limits():
    d = build_design("amb_1dof", {**DU, "N": 30, "M": 30, "Q": [[5e6, 0], [0, 0]],
                                  "R": [[1e-3]], "P": "Q", "var_wd": 1.0, "var_wx": 4e-10,
                                  "var_wn": 4e-10})
    assert d.closed_loop_radius < 0.9
    plant = get_plant("amb_1dof").instantiate({"i0": 0.7})
    res = simulate(plant, ReferenceController(d), 2e-4, 3000,
                   disturbance=lambda t: np.array([2.0]))
    assert abs(res.y[-300:].mean()) < 1e-8
    assert np.all(np.abs(res.u) <= 1.5 + 1e-9)


def test_more_outputs_than_inputs_tracks_the_controlled_one():
    d = build_design(CARTPOLE, DU)          # y = [p, theta], one force: p controlled
    assert d.qp.Gp is not None and d.closed_loop_radius < 1.0
    plant = d.plant
    res = simulate(plant, ReferenceController(d), d.Ts, 2000, reference=lambda t: [0.1],
                   disturbance=lambda t: 0.5 * np.ones(plant.nd))
    assert abs(res.y[-200:, 0].mean() - 0.1) < 1e-4


def test_the_gradient_maps_and_the_region_hold_u_prev():
    d = build_design("amb_cone", {**DU, "P": "dare"})
    reg = default_region(d)
    assert reg.u.size == d.model.nu and "u_prev" in reg.to_dict()
    Gt, Ut = gradient_map(d)
    assert np.array_equal(parameter_map(d), Gt)            # no rate rows: p = g
    rng = np.random.default_rng(0)
    nx, nd, nr = d.model.nx, d.aug.nd, d.targets.Hsel.shape[0]
    for _ in range(5):
        theta = rng.uniform(-1, 1, reg.half_widths.size) * reg.half_widths
        x, dh, r, up = np.split(theta, np.cumsum([nx, nd, nr]))
        xt, ut = d.targets(dh, r)
        np.testing.assert_allclose(Gt @ theta, d.gradient(x - xt, ut, dh, up), rtol=1e-10,
                                   atol=1e-9)
        np.testing.assert_allclose(Ut @ theta, ut, rtol=1e-12, atol=1e-15)


def test_design_json_round_trip_keeps_gp():
    d = build_design("amb_1dof", DU)
    back = DesignRecord.from_json(d.to_json())
    assert np.array_equal(back.qp.Gp, d.qp.Gp) and back.to_json() == d.to_json()
    assert "Gp" not in build_design("amb_1dof").to_dict()    # the OF-MPC layout is unchanged


@pytest.mark.parametrize("opt,val", [("Bd", [[1.0], [0.0]]), ("target", "constrained")])
def test_options_delta_u_rules_out_are_refused_by_name(opt, val):
    with pytest.raises(DesignError) as exc:
        build_design("amb_1dof", {**DU, opt: val})
    assert exc.value.field == "formulation" and opt in exc.value.message


def test_unstabilising_delta_u_design_is_refused_at_design_time():
    with pytest.raises(DesignError) as exc:      # the seed's form, no terminal weight
        build_design("amb_cone", {**DU, "N": 10, "M": 3, "alpha": 0.3, "P": "Q"})
    assert "[x; u_prev]" in exc.value.message and "P=dare" in exc.value.message


def test_the_pid_read_off_is_refused_for_delta_u(tmp_path):
    from ofmpc_gen.pipeline import generate_pid
    with pytest.raises(DesignError) as exc:
        generate_pid("amb_cone", {**DU, "P": "dare"}, str(tmp_path / "pid"))
    assert exc.value.field == "formulation"


def test_generated_delta_u_controller_verifies(tmp_path):
    from ofmpc_gen.certify.verify import verify
    from ofmpc_gen.pipeline import generate
    out = str(tmp_path / "du")
    _, cert = generate("amb_1dof", DU, out)
    assert cert.data["region"]["u_prev"]
    src = open(os.path.join(out, "amb_1dof.c"), encoding="utf-8").read()
    assert "u_prev - ut (delta-u form)" in src
    rep = verify(out, n=1000)
    assert rep["ok"], rep


def test_a_scheduled_delta_u_controller_is_refused_by_name():
    from ofmpc_gen.design.scheduled import ScheduleSettings
    with pytest.raises(DesignError) as exc:
        ScheduleSettings("amb_flywheel", DU, "omega", 0.0, 1000.0)
    assert exc.value.field == "formulation" and "formulation=ofmpc" in exc.value.message


@pytest.mark.parametrize("M", [1, 5, 12])
def test_delta_u_compiles_strictly_at_any_number_of_moves(M, tmp_path):
    from ofmpc_gen.certify.certificate import fixed_schedule
    from ofmpc_gen.codegen.writer import write_tree
    from ofmpc_gen.pipeline import render_all
    from ofmpc_gen.toolchain.build import build_controller
    d = build_design("amb_1dof", {**DU, "M": M})
    out = str(tmp_path / f"m{M}")
    write_tree(out, render_all(d, fixed_schedule(d, 4, method="ipm")))
    for prec in ("double", "float"):
        build_controller(out, prec, example=False)
