"""C peers of the benchmark, compiled with the same flags and driver as ours.

- DAQP (dual active set): its C sources from the PyPI source distribution of the
  installed ``daqp`` version (``pip download --no-binary :all: daqp==X``, kept in
  the bench work folder), set up once (H factorised), then per solve: the new
  linear term and a cold working set (``daqp_update_ldp(v | sense)``) and
  ``daqp_solve``.  Constraints as two-sided rows i_min - i0 <= Ku u_k <= i_max - i0.
- OSQP: the embedded C code its Python package generates (``codegen``, vector
  updates), settings eps_abs = eps_rel = 1e-6, cold start every solve
  (warm_starting off), per solve ``osqp_update_data_vec(q)`` + ``osqp_solve``.

Each builder returns ``(CProgram, None)`` or ``(None, reason it was skipped)``.
"""
from __future__ import annotations

import glob
import os
import subprocess
import sys
import tarfile
from typing import List, Optional, Tuple

import numpy as np

from ..codegen.env import render, static_source
from .harness import compile_program

OSQP_SETTINGS = dict(eps_abs=1e-6, eps_rel=1e-6, max_iter=10000, warm_starting=False,
                     polishing=False, verbose=False)


def qp_rows(spec):
    """(A, lower, upper) of the two-sided form lower <= A z <= upper (A = kron(I, Ku))."""
    A = np.kron(np.eye(spec.M), spec.Ku)
    up = np.tile(spec.b_up, spec.M)
    lo = -np.tile(spec.b_lo, spec.M) if spec.has_lower else np.full(up.size, -1e30)
    return A, lo, up


def _values(values) -> List[str]:
    """The entries of ``values`` (row-major) as round-trip C double literals."""
    return [repr(float(v)) for v in np.asarray(values, float).reshape(-1)]




def cache_dir() -> str:
    """Where the DAQP sources are kept between runs ($OFMPC_BENCH_CACHE or ~/.cache)."""
    return os.environ.get("OFMPC_BENCH_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "ofmpc_gen", "bench")


def daqp_sources(work: Optional[str] = None) -> Tuple[Optional[str], str]:
    """(csrc folder, '') of the installed daqp version's sdist, or (None, why not)."""
    work = cache_dir() if work is None else work
    try:
        from importlib.metadata import version
        ver = version("daqp")
    except Exception:  # noqa: BLE001 - any failure means: not installed
        return None, "daqp not installed (pip install daqp)"
    dest = os.path.join(work, "daqp-src")
    found = glob.glob(os.path.join(dest, f"daqp-{ver}", "csrc"))
    if found:
        return found[0], ""
    os.makedirs(dest, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--no-binary",
           ":all:", f"daqp=={ver}", "-d", dest]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    tars = glob.glob(os.path.join(dest, f"daqp-{ver}.tar.gz"))
    if proc.returncode != 0 or not tars:
        return None, f"could not get the daqp {ver} sdist (C sources): {proc.stderr.strip()[:200]}"
    with tarfile.open(tars[0]) as tf:
        tf.extractall(dest, filter="data") if sys.version_info >= (3, 12) else tf.extractall(dest)
    found = glob.glob(os.path.join(dest, f"daqp-{ver}", "csrc"))
    return (found[0], "") if found else (None, "daqp sdist has no csrc/ folder")


def build_daqp(spec, work: str, cc: Optional[str] = None):
    """Build DAQP's C sources (from its PyPI sdist) with a driver for these instances."""
    csrc, why = daqp_sources()
    if csrc is None:
        return None, why
    os.makedirs(work, exist_ok=True)
    A, lo, up = qp_rows(spec)
    with open(os.path.join(work, "bench_data.h"), "w", encoding="utf-8") as fh:
        fh.write(render("harness/daqp_data.h.j2", {
            "nv": spec.nv, "nc": A.shape[0], "arrays": [
                (n, _values(v)) for n, v in (("H", spec.H), ("A", A), ("BU", up), ("BL", lo))]}))
    adapter = os.path.join(work, "adapter_daqp.c")
    with open(adapter, "w", encoding="utf-8") as fh:
        fh.write(static_source("harness/daqp_adapter.c"))
    srcs = sorted(glob.glob(os.path.join(csrc, "src", "*.c")))
    prog = compile_program("daqp_c", work, [adapter, *srcs], spec.nv,
                           includes=[work, os.path.join(csrc, "include")], cc=cc)
    return prog, ""




def build_osqp_codegen(spec, work: str, cc: Optional[str] = None):
    """Generate OSQP's embedded C for this QP and build it with a driver."""
    try:
        import osqp
        import scipy.sparse as sp
    except ImportError:
        return None, "osqp not installed (pip install osqp)"
    A, lo, up = qp_rows(spec)
    m = osqp.OSQP()
    m.setup(sp.triu(sp.csc_matrix(spec.H), format="csc"), np.zeros(spec.nv),
            sp.csc_matrix(A), np.maximum(lo, -1e30), up, **OSQP_SETTINGS)
    if not hasattr(m, "codegen"):
        return None, "this osqp has no codegen"
    cg = os.path.join(work, "osqp_codegen")
    try:
        m.codegen(cg, prefix="bench_", force_rewrite=True, parameters="vectors", compile=False)
    except Exception as exc:  # noqa: BLE001 - report any codegen failure as a skip
        return None, f"osqp codegen failed: {exc}"
    adapter = os.path.join(work, "adapter_osqp.c")
    with open(adapter, "w", encoding="utf-8") as fh:
        fh.write(render("harness/osqp_adapter.c.j2", {"NV": str(spec.nv)}))
    srcs = sorted(glob.glob(os.path.join(cg, "src", "*.c"))) + \
        [os.path.join(cg, "bench_workspace.c")]
    incs = [cg, os.path.join(cg, "inc", "public"), os.path.join(cg, "inc", "private")]
    return compile_program("osqp_c", work, [adapter, *srcs], spec.nv, includes=incs, cc=cc), ""
