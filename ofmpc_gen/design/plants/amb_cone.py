"""Cone-shaped 5-DOF AMB rig of the seed's Chapter 4 (Table 4.1, eq. 4.1-4.6, 4.11).

State (centre-of-gravity coordinates)
    zeta = [z, x, y, theta_x, theta_y, dz, dx, dy, dtheta_x, dtheta_y]
and, with the optional coil current loop (``f_cl > 0``, eq. 4.6), the eight
coil currents appended.  Input u = [u_z, u_x1, u_y1, u_x2, u_y2] control
currents [A]; coil currents i = i0 + Ku u (eq. 4.5).  Disturbance
d = [F_z, F_x, F_y, M_x, M_y] [N, N, N, N m, N m].  Scheduling variable
w = [Omega] spin speed [rad/s] (gyroscopic coupling, Appendix A.2).
Output y = [z, x1, y1, x2, y2] in sensor coordinates (eq. 4.11).

Corrections of the printed seed (SEED_NOTES):
- Ku row 5 (coil 5, x2+) is [1 0 0 1 0]; the OCR prints it equal to row 6.
- beta defaults to 10 deg. Table 4.1 prints 0.98 rad, which reproduces neither
  the gain K of section 4.6.3 nor Table 4.3; 10 deg reproduces both (and
  cos 10 deg = 0.985, so the table most likely printed cos(beta)).  The printed
  value stays reachable with ``--set beta=0.98``.
- Gravity is applied as -m g cos(pi/4) on both x and y (Appendix A.2, g = 9.82).
- Force constant K = mu0 S N^2 cos(sigma) / 4 (eq. 4.2, Appendix A.2).
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from .base import CoilMap, Param, PlantModel, PlantSpec, check_bias, positive_param

MU0 = 4e-7 * math.pi

# eq. (4.5) with row 5 corrected (SEED_NOTES): coil j current = i0 + Ku[j] @ u.
# Coils: 1 y2+, 2 y2-, 3 y1+, 4 y1-, 5 x2+, 6 x2-, 7 x1+, 8 x1-.
KU = np.array([
    [1, 0, 0, 0, 1],
    [1, 0, 0, 0, -1],
    [-1, 0, 1, 0, 0],
    [-1, 0, -1, 0, 0],
    [1, 0, 0, 1, 0],
    [1, 0, 0, -1, 0],
    [-1, 1, 0, 0, 0],
    [-1, -1, 0, 0, 0],
], dtype=float)

PARAMS = (
    positive_param("g0", 0.45e-3, "m", "nominal air gap"),
    positive_param("m", 0.755, "kg", "rotor mass"),
    positive_param("Jp", 1.54e-4, "kg m^2", "polar moment of inertia"),
    positive_param("Jd", 31.68e-4, "kg m^2", "diametrical moment of inertia"),
    Param("beta", math.radians(10.0), "rad",
          "inclination of the magnetic core (10 deg, see SEED_NOTES; table prints 0.98)",
          lower=0.0, upper=math.pi / 2, lower_open=True),
    positive_param("b1", 55e-3, "m", "bearing 1 to centre of gravity"),
    positive_param("b2", 55e-3, "m", "bearing 2 to centre of gravity"),
    positive_param("c1", 29e-3, "m", "sensor plane 1 to centre of gravity"),
    positive_param("c2", 29e-3, "m", "sensor plane 2 to centre of gravity"),
    positive_param("Rm", 12.4e-3, "m", "effective radius of the cone"),
    positive_param("Nt", 82.0, "-", "coil turns"),
    positive_param("S", 118e-6, "m^2", "pole face area"),
    Param("sigma", math.pi / 8, "rad", "pole angle to the centre line", lower=0.0,
          upper=math.pi / 2),
    positive_param("i0", 1.5, "A", "bias current"),
    positive_param("i_max", 5.0, "A", "coil current limit"),
    Param("grav", 9.82, "m/s^2", "gravity (Appendix A.2; 0 switches it off)", lower=0.0),
    Param("omega", 0.0, "rad/s", "spin speed at which the model is linearised"),
    Param("f_cl", 0.0, "Hz", "coil current-loop bandwidth of eq. (4.6); 0 = ideal currents",
          lower=0.0),
    positive_param("force_scale", 1.0, "-",
                   "multiplies the force constant K (model-mismatch studies; 1 = nominal)"),
)


def force_constant(p: Mapping[str, float]) -> float:
    """K = mu0 S N^2 cos(sigma) / 4 [N m^2 / A^2], eq. (4.2), times ``force_scale``."""
    return p.get("force_scale", 1.0) * MU0 * p["S"] * p["Nt"] ** 2 * math.cos(p["sigma"]) / 4.0


def sensor_matrix(p: Mapping[str, float]) -> np.ndarray:
    """T of eq. (4.11): [z, x1, y1, x2, y2] = T [z, x, y, theta_x, theta_y]."""
    c1, c2 = p["c1"], p["c2"]
    return np.array([
        [1, 0, 0, 0, 0],
        [0, 1, 0, 0, c1],
        [0, 0, 1, -c1, 0],
        [0, 1, 0, 0, -c2],
        [0, 0, 1, c2, 0],
    ], dtype=float)


def _air_gaps(p, pos):
    z, x, y, tx, ty = (pos[k] for k in range(5))
    sb, cb = math.sin(p["beta"]), math.cos(p["beta"])
    g0, b1, b2 = p["g0"], p["b1"], p["b2"]
    return [  # eq. (4.3)
        g0 - z * sb - cb * (y + b2 * tx), g0 - z * sb + cb * (y + b2 * tx),
        g0 + z * sb - cb * (y - b1 * tx), g0 + z * sb + cb * (y - b1 * tx),
        g0 - z * sb - cb * (x - b2 * ty), g0 - z * sb + cb * (x - b2 * ty),
        g0 + z * sb - cb * (x + b1 * ty), g0 + z * sb + cb * (x + b1 * ty),
    ]


def _accelerations(p, pos, vel, coil_i, d, omega):
    """Right-hand side of eq. (4.1) with gyroscopic terms and gravity (Appendix A.2)."""
    import casadi as ca  # lazily: the command line lists plants without it
    K = force_constant(p)
    gaps = _air_gaps(p, pos)
    F = [K * coil_i[j] ** 2 / gaps[j] ** 2 for j in range(8)]
    F1, F2, F3, F4, F5, F6, F7, F8 = F
    sb, cb = math.sin(p["beta"]), math.cos(p["beta"])
    b1, b2, Rm, m, Jd, Jp = p["b1"], p["b2"], p["Rm"], p["m"], p["Jd"], p["Jp"]
    weight = m * p["grav"] * math.cos(math.pi / 4)
    Fz, Fx, Fy, Mx, My = d[0], d[1] - weight, d[2] - weight, d[3], d[4]
    return ca.vertcat(
        ((F1 + F2 + F5 + F6) * sb - (F3 + F4 + F7 + F8) * sb + Fz) / m,
        ((F5 - F6 + F7 - F8) * cb + Fx) / m,
        ((F1 - F2 + F3 - F4) * cb + Fy) / m,
        (((F1 - F2) * b2 + (F4 - F3) * b1) * cb + (F2 - F1 + F3 - F4) * Rm * sb + Mx) / Jd
        - Jp * omega * vel[4] / Jd,
        (((F6 - F5) * b2 + (F7 - F8) * b1) * cb + (F5 - F6 + F8 - F7) * Rm * sb + My) / Jd
        + Jp * omega * vel[3] / Jd,
    )


def build(p: Mapping[str, float]) -> PlantModel:
    """The CasADi model of the cone rig for the parameter values ``p`` (see the module docstring)."""
    import casadi as ca  # lazily: the command line lists plants without it
    check_bias(p)
    current_loop = p["f_cl"] > 0.0
    nx = 18 if current_loop else 10
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", 5)
    d = ca.SX.sym("d", 5)
    w = ca.SX.sym("w", 1)
    pos, vel = x[0:5], x[5:10]
    i_ref = p["i0"] + ca.mtimes(ca.DM(KU), u)
    if current_loop:
        w_cl = 2.0 * math.pi * p["f_cl"]
        coil_i = ca.fmax(x[10:18], 0.0)
        didt = w_cl * (i_ref - x[10:18])
    else:
        coil_i = ca.fmax(i_ref, 0.0)
    acc = _accelerations(p, pos, vel, [coil_i[j] for j in range(8)], d, w[0])
    xdot = ca.vertcat(vel, acc, didt) if current_loop else ca.vertcat(vel, acc)
    T = sensor_matrix(p)
    y = ca.mtimes(ca.DM(T), pos)
    names = ("z", "x", "y", "theta_x", "theta_y", "dz", "dx", "dy", "dtheta_x", "dtheta_y")
    sensor_names = ("z", "x1", "y1", "x2", "y2", "dz", "dx1", "dy1", "dx2", "dy2")
    Tx = np.kron(np.eye(2), T)
    x0 = np.zeros(nx)
    if current_loop:
        coil_names = tuple(f"i{j + 1}" for j in range(8))
        names, sensor_names = names + coil_names, sensor_names + coil_names
        Tx = np.block([[Tx, np.zeros((10, 8))], [np.zeros((8, 10)), np.eye(8)]])
        x0[10:] = p["i0"]
    return PlantModel(
        name="amb_cone", params=dict(p), x=x, u=u, d=d, w=w, xdot=xdot, y=y,
        state_names=names, input_names=("u_z", "u_x1", "u_y1", "u_x2", "u_y2"),
        dist_names=("F_z", "F_x", "F_y", "M_x", "M_y"),
        output_names=("z", "x1", "y1", "x2", "y2"),
        x0=x0, u0=np.zeros(5), d0=np.zeros(5), w0=np.array([p["omega"]]),
        coil=CoilMap(Ku=KU.copy(), i0=np.full(8, p["i0"]), i_max=p["i_max"], i_min=0.0),
        state_transform=Tx, transformed_state_names=sensor_names,
        input_units=("A",) * 5, output_units=("m",) * 5,
        output_scale=np.full(5, p["g0"]),
        sensor_range=np.full(5, p["g0"]),    # the air gap: the rotor cannot leave it
        # static unbalance turns (F_x, F_y), couple unbalance (M_x, M_y), at omega = w[0]
        synchronous=(("F_x", "F_y"), ("M_x", "M_y")), spin_input=0,
    )


SPEC = PlantSpec(
    name="amb_cone",
    description="cone-shaped 5-DOF AMB (seed ch. 4, Table 4.1): 10 states, 5 control currents, 8 coils",
    params=PARAMS,
    build=build,
    design_defaults={
        "Ts": 0.25e-3,
        "N": 30,
        "M": 2,
        "alpha": 0.5,
        "P": "Q",
        "rho": 1.0,
        "var_wx": 0.0,       # Table 4.3: var{w_q} = 0
        "var_wd": 0.01 ** 2,  # var{w_d} = 0.01^2 I
        "var_wn": (5e-6) ** 2,  # var{w_n} = (5e-6)^2 I
        "u_scale": 3.5,       # eq. (4.22b): u_max = i_max - i0
        "y_frac": 0.25,       # eq. (4.22a): 25 % of the clearance
        "u_frac": 0.5,        # eq. (4.22b), see weights.py for the reading chosen
    },
    # the seed's run-up (sec. 4.7.5, cone-runup): to 20,000 rpm
    schedule_ranges={"omega": (0.0, 20000.0 * math.pi / 30.0)},
)
