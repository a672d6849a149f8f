"""The bare-metal measurement image of a generated controller, and its host twin.

The static harness lives in ``templates/firmware/`` (shipped in the wheel):

- ``start.c``: vectors, reset handler (FPU on, ``.data`` copied from flash and checked,
  ``.bss`` cleared), semihosting output and exit, a fault handler printing the PC;
- ``meas.S``: ``meas_call``, the measured call between two SysTick reads, the empty
  function, the vernier sync and the calibration kernels;
- ``bench.c`` / ``bench.h``: timers, stack painting, one output record per call;
- ``ctrl_main.c`` (a controller function over baked-in inputs), ``cal_main.c``
  (calibration), ``host_emit.c`` (stdout for the host build), ``link.ld``.

Per build only two small files are written: ``bench_cfg.h`` (which function, its
sizes) and ``bench_in.c`` (the inputs as exact hexadecimal literals of the build's real
type).  The controller objects come from the folder's manifest
(:func:`ofmpc_gen.toolchain.mcu.compile_objects`); a speed-scheduled folder's are the
scheduler and every cell (:mod:`.folders`), its step's input row is ``[y; omega]`` and
omega goes by value in s0 / d0 (``-DBENCH_FP_ARG``).
"""
from __future__ import annotations

import os
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..codegen.abi import symbol
from ..codegen.env import render, templates_dir
from ..errors import DesignError
from .compile import find_compiler
from .folders import call_shape, folder_defines, folder_name, folder_sources
from .footprint import run_tool
from .mcu import CROSS, TARGETS

#: Harness flags (the controller objects use :data:`ofmpc_gen.toolchain.mcu.MCU_OPT`);
#: the start-up copy loops must not become memcpy calls before .data exists.
HARNESS_FLAGS = ["-O2", "-std=c99", "-ffunction-sections", "-fdata-sections",
                 "-fno-tree-loop-distribute-patterns", "-Wall"]
#: Host build of the same calls (ISO C: no contraction, as on the target).
HOST_FLAGS = ["-O2", "-std=c99", "-fno-math-errno", "-ffp-contract=off"]
HARNESS_SOURCES = ("start.c", "bench.c", "meas.S")
#: The measured functions: C name suffix, input and output lengths from the record.
FUNCTIONS = ("step", "qp_solve")


def firmware_dir() -> str:
    """The folder of the static harness (``templates/firmware``)."""
    return str(templates_dir() / "firmware")


def hex_literal(v: float, precision: str) -> str:
    """Exact C99 literal of ``v`` rounded to ``precision`` (hexadecimal floating point).

    Parameters
    ----------
    v : float
        Value.
    precision : {"float", "double"}
        The C type; a float literal gets the ``f`` suffix.

    Returns
    -------
    str
        E.g. ``0x1.99999ap-4f``; infinities and NaN as GCC built-ins.
    """
    x = float(np.float32(v)) if precision == "float" else float(v)
    suffix = "f" if precision == "float" else ""
    if np.isnan(x):
        return f"__builtin_nan{suffix}(\"\")"
    if np.isinf(x):
        return ("-" if x < 0 else "") + f"__builtin_inf{suffix}()"
    return x.hex() + suffix


def _write(path: str, text: str) -> str:
    """Write ``text`` to ``path``; return ``path``."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


def call_rows(ctrl_dir: str, function: str, rows) -> Tuple[np.ndarray, int, int]:
    """The input rows of the calls, checked against the controller's sizes.

    Parameters
    ----------
    ctrl_dir : str
        Generated controller folder (its design.json gives NY, NU, NV), or a scheduled
        one (:func:`ofmpc_gen.toolchain.folders.call_shape`).
    function : {"step", "qp_solve"}
        ``step`` takes y[NY] (scheduled: [y; omega], NY + 1) and writes u[NU];
        ``qp_solve`` takes g[NV], writes z[NV].
    rows : array_like, shape (n, NY) or (n, NV)
        One row per call.

    Returns
    -------
    rows : ndarray of float64, shape (n, m)
    nin, nout : int
        Input and output lengths.
    """
    if function not in FUNCTIONS:
        raise DesignError("function", f"must be one of {', '.join(FUNCTIONS)}, got {function!r}")
    shape = call_shape(ctrl_dir, function)
    nin, nout = shape.nin, shape.nout
    rows = np.asarray(rows, dtype=float)
    rows = rows.reshape(len(rows), -1) if rows.size else rows.reshape(0, nin)
    if len(rows) == 0 or rows.shape[1] != nin:
        raise DesignError("inputs", f"{function} needs one or more rows of length {nin}, "
                                    f"got shape {rows.shape}")
    return rows, nin, nout


def write_inputs(path: str, name: str, rows: np.ndarray, precision: str) -> str:
    """Write ``bench_in.c``: ``const <name>_real bench_in[n][m]`` and ``bench_n``.

    Parameters
    ----------
    path : str
        File to write.
    name : str
        Controller name.
    rows : ndarray, shape (n, m)
        One row per call.
    precision : {"float", "double"}
        Rounding of the literals (the build's real type).

    Returns
    -------
    str
        ``path``.
    """
    return _write(path, render("firmware/bench_inputs.c.j2", {
        "name": name, "ncol": rows.shape[1],
        "rows": [[hex_literal(v, precision) for v in r] for r in rows]}))


def write_config(path: str, name: str, function: str, nin: int, nout: int,
                 fp_arg: bool = False) -> str:
    """Write ``bench_cfg.h``: the controller and the function ``ctrl_main.c`` calls.

    Parameters
    ----------
    path : str
        File to write.
    name : str
        Controller name.
    function : {"step", "qp_solve"}
        ``<name>_step(ws, y, NULL, u)`` or ``<name>_qp_solve(ws, g, z)``.
    nin, nout : int
        Length of one input row and of the output vector.
    fp_arg : bool
        The scheduled step: ``<name>_step(ws, y, NULL, omega, u)`` with omega the row's
        last entry (BENCH_REG_ARGS and BENCH_FP for the target's registers).

    Returns
    -------
    str
        ``path``.
    """
    return _write(path, render("firmware/bench_cfg.h.j2", {
        "name": name, "function": function, "nin": nin, "nout": nout, "fp_arg": fp_arg}))


def link_image(work: str, target: str, sources: Sequence[str], objs: Sequence[str] = (),
               includes: Sequence[str] = (), defines: Sequence[str] = (),
               stem: str = "image") -> str:
    """Compile the harness and ``sources``, link them with ``objs`` into ``<stem>.elf``.

    Parameters
    ----------
    work : str
        Build folder (also gets ``<stem>.map``).
    target : str
        A key of :data:`ofmpc_gen.toolchain.mcu.TARGETS`.
    sources : sequence of str
        Sources besides start-up, bench.c and meas.S (e.g. ``ctrl_main.c``).
    objs : sequence of str
        Prebuilt objects (the controller).
    includes, defines : sequence of str
        Extra ``-I`` folders and ``-D`` flags for the harness.
    stem : str
        Name of the image.

    Returns
    -------
    str
        Path of the ELF image (memcpy and memset from newlib's libc for the target).
    """
    fw = firmware_dir()
    elf = os.path.join(work, f"{stem}.elf")
    srcs = [os.path.join(fw, s) for s in HARNESS_SOURCES] + list(sources)
    run_tool([CROSS, *TARGETS[target]["flags"], *HARNESS_FLAGS,
              *[f"-I{d}" for d in (fw, work, *includes)], *defines, "-nostartfiles",
              "-T", os.path.join(fw, "link.ld"), "-Wl,--gc-sections",
              f"-Wl,-Map={os.path.join(work, stem + '.map')}", "-o", elf, *srcs, *objs,
              "-lc", "-lgcc"], cwd=work)
    return elf


def controller_image(ctrl_dir: str, objs: Sequence[str], rows: np.ndarray, *, target: str,
                     precision: str, function: str, work: str,
                     vernier: bool = False) -> Tuple[str, str]:
    """Link the image measuring ``<name>_<function>`` over ``rows`` with ``objs``.

    Parameters
    ----------
    ctrl_dir : str
        Generated controller folder.
    objs : sequence of str
        Its objects for ``target`` and ``precision``
        (:func:`ofmpc_gen.toolchain.mcu.compile_objects`).
    rows : ndarray, shape (n, m)
        One input row per call (checked by :func:`call_rows`).
    target, precision, function : str
        See :func:`ofmpc_gen.toolchain.qemu.count_calls`.
    work : str
        Build folder for this image.
    vernier : bool
        Build the vernier mode (every call 40 times from the same workspace).

    Returns
    -------
    elf : str
        Image path.
    symbol : str
        The measured function's exported symbol (precision-suffixed, e.g.
        ``amb_cone_step_f32``: :func:`ofmpc_gen.codegen.abi.symbol`).
    """
    name = folder_name(ctrl_dir)
    rows, nin, nout = call_rows(ctrl_dir, function, rows)
    fp_arg = call_shape(ctrl_dir, function).fp_arg
    os.makedirs(work, exist_ok=True)
    write_config(os.path.join(work, "bench_cfg.h"), name, function, nin, nout, fp_arg)
    srcs = [os.path.join(firmware_dir(), "ctrl_main.c"),
            write_inputs(os.path.join(work, "bench_in.c"), name, rows, precision)]
    elf = link_image(work, target, srcs, objs, includes=[ctrl_dir],
                     defines=folder_defines(ctrl_dir, precision)
                     + (["-DBENCH_FP_ARG"] if fp_arg else [])
                     + (["-DBENCH_VERNIER"] if vernier else []))
    return elf, symbol(name, function, precision)


def host_program(ctrl_dir: str, rows: np.ndarray, *, function: str, precision: str,
                 work: str, cc: Optional[str] = None) -> str:
    """Build the host twin of :func:`controller_image` (same ``ctrl_main.c``, no timing).

    Parameters
    ----------
    ctrl_dir : str
        Generated controller folder (its manifest's library sources are compiled in; of a
        scheduled folder, the scheduler's and every cell's).
    rows : ndarray, shape (n, m)
        Input rows.
    function, precision : str
        As for :func:`controller_image`.
    work : str
        Build folder.
    cc : str, optional
        Host C compiler (default: :func:`ofmpc_gen.toolchain.compile.find_compiler`).

    Returns
    -------
    str
        The executable; it prints one ``R`` record per call.
    """
    name = folder_name(ctrl_dir)
    rows, nin, nout = call_rows(ctrl_dir, function, rows)
    fw = firmware_dir()
    os.makedirs(work, exist_ok=True)
    write_config(os.path.join(work, "bench_cfg.h"), name, function, nin, nout,
                 call_shape(ctrl_dir, function).fp_arg)
    srcs: List[str] = [os.path.join(fw, f) for f in ("ctrl_main.c", "bench.c", "host_emit.c")]
    srcs += [write_inputs(os.path.join(work, "bench_in.c"), name, rows, precision)]
    exe = os.path.join(work, "host_bench")
    run_tool([*find_compiler(cc).split(), *HOST_FLAGS, "-DBENCH_HOST",
              *folder_defines(ctrl_dir, precision), f"-I{fw}", f"-I{work}", f"-I{ctrl_dir}",
              "-o", exe, *srcs, *folder_sources(ctrl_dir), "-lm"])
    return exe


__all__ = ["FUNCTIONS", "HARNESS_FLAGS", "HOST_FLAGS", "call_rows", "controller_image",
           "firmware_dir", "hex_literal", "host_program", "link_image",
           "write_config", "write_inputs"]
