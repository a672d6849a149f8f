"""Design sweeps (stage 8): many candidates designed, optionally generated and certified,
and measured, on a Dask distributed cluster or in this process.

    python cli.py sweep amb_cone --grid alpha=0.2,0.5 --grid rho=1,3 --out sweeps/cone

- :mod:`.space`: the candidates (grid or random draws) and their keys;
- :mod:`.metrics`: what is measured, by group;
- :mod:`.task`: one candidate, a pure function of (plant, settings, seed, configuration);
- :mod:`.engine`: serial, LocalCluster or an existing cluster;
- :mod:`.store`: the sweep's folder (rows, table as CSV and Parquet);
- :mod:`.pareto`: the front, the recommended candidate, the plots;
- :mod:`.run`: the orchestrator; :mod:`.html`: the sweep's section of ``report --html``.

This package sits after ``bench`` (it uses its callgrind and QEMU harnesses) and before
``cli``.  Nothing here imports Dask at import time.
"""
from __future__ import annotations

from .run import SweepSpec, run_sweep

__all__ = ["SweepSpec", "run_sweep"]
