"""The scenarios by name: their module and one-line description (no heavy import).

The command line lists them from here; :func:`load` imports a scenario's module only
when it runs.  Each module defines ``SCENARIOS = {name: (function, default parameters)}``.
"""
from __future__ import annotations

from importlib import import_module
from typing import Callable, Dict, Mapping, Tuple

#: name -> (module of this package, description)
SCENARIOS: Dict[str, Tuple[str, str]] = {
    "amb1dof-step": ("amb1dof",
            'disturbance-current steps (Fig. 3.3, 3.4)'),
    "amb1dof-bias-mismatch": ("amb1dof",
            'plant bias 0.3-0.7 A vs model 0.5 A; OF-MPC vs plain MPC (Fig. 3.5)'),
    "amb1dof-load": ("amb1dof",
            'known loads up to one magnet off (Fig. 3.7)'),
    "cone-liftup": ("cone",
            'lift-up from the backup bearings, gravity on; P = Q vs DARE (Fig. 4.5, 4.6, 4.14)'),
    "cone-impact": ("cone",
            'impacts on z, x, y with 5 um noise for rho^2 = 0, 1, 10 (Fig. 4.7-4.9)'),
    "cone-runup": ("cone",
            'spin-speed ramp to 20 000 rpm with a G2.5 unbalance, design at standstill (sec. 4.7.5)'),
    "rotor-speed": ("rotor",
            'gyroscopic rim rotor (amb_flywheel, Jp/Jd 0.88) to 30 000 rpm: standstill design vs a design per speed, spectral radius, ISO 14839-3 peak, Campbell'),
    "rotor-runup": ("flywheel",
            'amb_flywheel run-up to 30 000 rpm with a G2.5 unbalance: standstill design, speed-scheduled OF-MPC, scheduled + unbalance rejection; orbit, ISO zones, cells'),
    "cone-axial-vs-pid": ("pid",
            'axial disturbance-current pulses, OF-MPC (reduced observer) vs decentralised PIDs, coils saturated to [0, i_max] (Fig. 4.11, 4.19-4.21)'),
    "cone-sensitivity": ("sensitivity",
            'output sensitivity per channel, alpha x rho^2, ISO 14839-3 zones, OF-MPC+RO vs PID, swept-sine check (Fig. 4.15-4.18)'),
    "fault-sensor-stuck": ("faults",
            'a sensor channel frozen at its last value for stuck_s, then back'),
    "fault-sensor-nan": ("faults",
            'a sensor channel reads NaN for drop_ms (status BAD_MEASUREMENT)'),
    "fault-sensor-range": ("faults",
            'a sensor channel reads beyond the air gap for drop_ms (OUT_OF_RANGE)'),
    "fault-amp-saturation": ("faults",
            'amplifiers clip the coil currents below i_max; 30 N impact'),
    "fault-coil-half": ("faults",
            'one coil loses half its force; 30 N impact'),
    "fault-bias-drift": ("faults",
            "the amplifiers' bias current drifts away from the model's i0"),
    "fault-mismatch-mc": ("faults_mc",
            'Monte Carlo of k_s (+-30 %) and k_i (+-20 %) mismatch, seeded'),
}


def description(name: str) -> str:
    """The one-line description of scenario ``name``."""
    return SCENARIOS[name][1]


def load(name: str) -> Tuple[Callable, Mapping]:
    """(function, default parameters) of scenario ``name`` (imports its module)."""
    module = import_module(f".{SCENARIOS[name][0]}", __package__)
    return module.SCENARIOS[name]


__all__ = ["SCENARIOS", "description", "load"]
