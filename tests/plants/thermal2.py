"""Two heated zones coupled by conduction: a stable plant without an integrator, for the
constrained target selector (``target=constrained``).

State x = [T1, T2], the zones' temperature rise above ambient [K]; inputs u = heater
powers [W], 0 <= u <= p_max; disturbances d = heat flows into each zone [W]; outputs
y = [T1, T2], both controlled.  A setpoint that would need more than p_max (or less than
nothing) is out of reach: the constrained targets hold the reachable temperatures closest
to it instead of asking the heaters for the impossible.
"""
import casadi as ca
import numpy as np

from ofmpc_gen.design.plants import PlantModel, PlantSpec, positive_param

PARAMS = (
    positive_param("C", 50.0, "J/K", "heat capacity of each zone"),
    positive_param("k", 0.2, "W/K", "loss of each zone to ambient"),
    positive_param("k12", 0.1, "W/K", "conduction between the zones"),
    positive_param("p_max", 12.0, "W", "heater power limit"),
    positive_param("T0", 20.0, "K", "operating temperature rise of both zones"),
)


def build(p):
    """The CasADi model of the two zones for the parameter values ``p``."""
    x, u, d, w = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("d", 2), ca.SX.sym("w", 0)
    flow = p["k12"] * (x[0] - x[1])
    xdot = ca.vertcat(u[0] - p["k"] * x[0] - flow + d[0],
                      u[1] - p["k"] * x[1] + flow + d[1]) / p["C"]
    t0 = p["T0"]
    return PlantModel(
        name="thermal2", params=dict(p), x=x, u=u, d=d, w=w, xdot=xdot, y=ca.vertcat(x[0], x[1]),
        state_names=("T1", "T2"), input_names=("P1", "P2"), dist_names=("q1", "q2"),
        output_names=("T1", "T2"), x0=np.array([t0, t0]), u0=np.array([p["k"] * t0] * 2),
        d0=np.zeros(2), w0=np.zeros(0),
        input_limits=(np.zeros(2), np.array([p["p_max"]] * 2)),
        input_units=("W", "W"), output_units=("K", "K"), output_scale=np.array([20.0, 20.0]))


SPEC = PlantSpec(
    name="thermal2", description="two heated zones, both temperatures controlled (2 x 2)",
    params=PARAMS, build=build,
    design_defaults={"Ts": 1.0, "N": 40, "M": 2, "alpha": 0.6, "P": "dare",
                     "var_wx": 1e-6, "var_wd": 1e-2, "var_wn": 1e-4, "target": "constrained"},
)
