"""Exact executed-instruction counts of a generated controller on an emulated Cortex-M.

The folder's library (its manifest) is cross-compiled for the target
(:func:`ofmpc_gen.toolchain.mcu.compile_objects`, the flags of ``build --target``) and
linked with the static harness of ``templates/firmware/`` (:mod:`.firmware`) into a
bare-metal image for a QEMU board: ``mps2-an386`` (Cortex-M4F, float) or
``mps2-an500`` (Cortex-M7, float or double).  The image replays a sequence of inputs
baked in as a const array and calls ``<name>_step(ws, y, NULL, u)`` or
``<name>_qp_solve(ws, g, z)`` once per row between two SysTick reads; QEMU runs with
``-icount`` (:mod:`.emulate`: exact at ``shift >= 7``).  The count of a call is the
function's own instructions from entry to return inclusive (memcpy / memset from
newlib included; an empty function counts 1): the fixed instructions of the
measurement are measured on an empty function in every run and subtracted.

The same calls run in a host build of the same harness (:func:`host_outputs`), and
:func:`compare_outputs` compares the output bits: both sides compile ISO C without
contraction, so IEEE single / double results agree bit for bit.
:func:`qemu_compare` is that comparison for the float build on the Cortex-M4F.
"""
from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from .emulate import (DEFAULT_SHIFT, EMPTY_COUNT, OVERHEAD, PHASES, QemuError, call_insns,
                      missing_tools, parse_records, run_qemu, words_to_values, work_dir)
from .firmware import call_rows, controller_image, host_program
from .folders import folder_name
from .footprint import image_footprint, section_sizes
from .mcu import MCU_OPT, TARGETS, check_target, compile_objects


@dataclass(frozen=True, eq=False)
class CallCounts:
    """Executed instructions of every call of one controller function on one target.

    Attributes
    ----------
    controller, target, machine, precision : str
        What ran where (``machine`` is the QEMU board).
    function : str
        The measured function as the header names it, e.g. ``amb_cone_step``.
    symbol : str
        Its exported symbol in this precision, e.g. ``amb_cone_step_f32``.
    shift : int
        ``-icount`` shift of the run; ``vernier`` the 40-phase mode at shift 0.
    counts : ndarray of int64
        Instructions per call (exact when ``max_error`` is 0).
    max_error : int
        Bound of the error of every count (0 at ``shift >= 7`` or with the vernier).
    overhead : int
        Instructions of the measurement subtracted (the ``blx`` and the second read).
    status : ndarray of int32
        Return value of every call.
    outputs : ndarray of float64
        u (step) or z (qp_solve) of every call; ``output_words`` their raw 32-bit words.
    stack_measured_bytes : int
        Deepest painted-stack use below the call over all calls [bytes].
    footprint : dict
        :func:`ofmpc_gen.toolchain.footprint.image_footprint` of the image.
    flags : str
        Compiler flags of the controller objects.
    """

    controller: str
    target: str
    machine: str
    precision: str
    function: str
    symbol: str
    shift: int
    vernier: bool
    counts: np.ndarray
    max_error: int
    overhead: int
    status: np.ndarray
    outputs: np.ndarray
    output_words: np.ndarray
    stack_measured_bytes: int
    footprint: Dict[str, object] = field(default_factory=dict)
    flags: str = ""

    @property
    def calls(self) -> int:
        """Number of measured calls."""
        return int(len(self.counts))

    def stats(self) -> Dict[str, float]:
        """min, median, max, mean and spread = (max - min) / median of the counts."""
        c = self.counts
        med = float(np.median(c))
        return {"min": int(c.min()), "median": med, "max": int(c.max()),
                "mean": float(c.mean()), "spread": float((c.max() - c.min()) / med)}

    def summary(self) -> dict:
        """JSON-able summary: settings, :meth:`stats`, status counts, stack, footprint."""
        vals, nums = np.unique(self.status, return_counts=True)
        return {"controller": self.controller, "target": self.target,
                "machine": self.machine, "precision": self.precision,
                "function": self.function, "symbol": self.symbol, "shift": self.shift,
                "vernier": self.vernier,
                "calls": self.calls, **self.stats(), "max_error": self.max_error,
                "overhead": self.overhead, "argmax": int(np.argmax(self.counts)),
                "status_counts": {str(int(v)): int(n) for v, n in zip(vals, nums)},
                "stack_measured_bytes": self.stack_measured_bytes,
                "footprint": self.footprint, "flags": self.flags}


def analyse_output(text: str, shift: int, precision: str, vernier: bool = False) -> dict:
    """Per-call counts, outputs and stack use from the output of a controller image.

    Parameters
    ----------
    text : str
        Output of :func:`ofmpc_gen.toolchain.emulate.run_qemu`.
    shift : int
        icount shift of that run.
    precision : {"float", "double"}
        Real type of the outputs.
    vernier : bool
        Vernier image (every phase of a call must give the same outputs and status).

    Returns
    -------
    dict
        The array fields of :class:`CallCounts` (``counts``, ``max_error``,
        ``overhead``, ``status``, ``outputs``, ``output_words``,
        ``stack_measured_bytes``).
    """
    head_e, _ = parse_records(text, "E")
    head, words = parse_records(text, "R")
    if len(head) == 0:
        raise QemuError(["analyse"], text[-2000:], "no measured call in the output")
    insns, max_error, first = call_insns(head, shift, vernier)
    empty, _, _ = call_insns(head_e, shift, vernier)
    if max_error == 0 and np.any(empty != OVERHEAD + EMPTY_COUNT):
        raise QemuError(["analyse"], "", f"empty-call counts {np.unique(empty)} != "
                                         f"{OVERHEAD + EMPTY_COUNT}")
    overhead = int(np.median(empty)) - EMPTY_COUNT if max_error == 0 else OVERHEAD
    w = np.array(words, dtype=np.uint32)
    if vernier and np.any(np.diff(np.c_[w, head[:, 5]].reshape(len(first), PHASES, -1),
                                  axis=1)):
        raise QemuError(["analyse"], "", "vernier: the phases of a call gave other outputs")
    return {"counts": insns - overhead, "max_error": max_error, "overhead": overhead,
            "status": head[first, 5].astype(np.int32), "output_words": w[first],
            "outputs": words_to_values([words[i] for i in first], precision),
            "stack_measured_bytes": int(np.max(head[:, 6] - head[:, 7]))}


def measure(ctrl_dir: str, objs, rows, *, target: str, precision: str, function: str,
            work: str, shift: int = DEFAULT_SHIFT, vernier: bool = False,
            timeout: float = 600.0) -> CallCounts:
    """Link the image of ``function`` over ``rows`` with prebuilt objects, run and count.

    Parameters
    ----------
    ctrl_dir : str
        Generated controller folder.
    objs : sequence of str
        Its objects for ``target`` and ``precision``
        (:func:`ofmpc_gen.toolchain.mcu.compile_objects`, kept for several functions).
    rows, target, precision, function, shift, vernier, timeout
        As for :func:`count_calls`.
    work : str
        Build folder of this image.

    Returns
    -------
    CallCounts
    """
    ctrl_dir = os.path.abspath(ctrl_dir)
    rows, _, _ = call_rows(ctrl_dir, function, rows)
    if vernier and any(v for k, v in section_sizes(objs).items() if k in ("data", "bss")):
        raise QemuError(["vernier"], "", "the controller has static data outside its "
                                         "workspace: the phases would not start alike")
    elf, sym = controller_image(ctrl_dir, objs, rows, target=target, precision=precision,
                                 function=function, work=work, vernier=vernier)
    res = analyse_output(run_qemu(elf, target, shift, timeout), shift, precision, vernier)
    if len(res["counts"]) != len(rows):
        raise QemuError(["analyse"], "", f"{len(res['counts'])} of {len(rows)} calls reported")
    name = folder_name(ctrl_dir)
    fp = image_footprint(objs, elf, sym, "bench_ws")
    return CallCounts(controller=name, target=target, machine=str(TARGETS[target]["machine"]),
                      precision=precision, function=f"{name}_{function}", symbol=sym,
                      shift=shift, vernier=vernier, footprint=fp,
                      flags=" ".join([*TARGETS[target]["flags"], *MCU_OPT]), **res)


def count_calls(ctrl_dir: str, rows, *, target: str = "cortex-m4f",
                precision: str = "float", function: str = "step",
                work: Optional[str] = None, shift: int = DEFAULT_SHIFT,
                vernier: bool = False, timeout: float = 600.0) -> CallCounts:
    """Executed Thumb-2 instructions of every call of a generated controller function.

    Parameters
    ----------
    ctrl_dir : str
        Generated controller folder.
    rows : array_like, shape (n, NY) or (n, NV)
        One row per call: measurements y (``function="step"``) or QP linear terms g
        (``function="qp_solve"``); the workspace is initialised once, before the first.
    target : {"cortex-m4f", "cortex-m7"}
        mps2-an386 (Cortex-M4F, float only) or mps2-an500 (Cortex-M7, float or double).
    precision : {"float", "double"}
        Real type of the build.
    function : {"step", "qp_solve"}
        The function measured.
    work : str, optional
        Build folder, kept (default: a temporary one, removed).
    shift : int
        icount shift: >= 7 (default 7) exact, 0 a resolution of 40 unless ``vernier``.
    vernier : bool
        Exact at ``shift = 0``: 40 runs of every call from the same workspace.
    timeout : float
        Seconds for the emulator.

    Returns
    -------
    CallCounts
    """
    check_target(target, precision)
    with work_dir(work, "ofmpc_qemu_") as wd:
        objs = compile_objects(ctrl_dir, target, precision, os.path.join(wd, "obj"))
        return measure(ctrl_dir, objs, rows, target=target, precision=precision,
                       function=function, work=os.path.join(wd, function), shift=shift,
                       vernier=vernier, timeout=timeout)


def host_outputs(ctrl_dir: str, rows, *, function: str = "step", precision: str = "float",
                 work: Optional[str] = None, cc: Optional[str] = None) -> dict:
    """The same calls in a host build (``-O2 -std=c99 -ffp-contract=off``).

    Parameters
    ----------
    ctrl_dir : str
        Generated controller folder.
    rows : array_like
        Input rows, as for :func:`count_calls`.
    function, precision : str
        As for :func:`count_calls`.
    work : str, optional
        Build folder, kept (default: a temporary one).
    cc : str, optional
        Host C compiler.

    Returns
    -------
    dict
        ``outputs`` (float64), ``output_words`` (uint32) and ``status`` per call.
    """
    ctrl_dir = os.path.abspath(ctrl_dir)
    with work_dir(work, "ofmpc_host_") as wd:
        exe = host_program(ctrl_dir, rows, function=function, precision=precision,
                           work=wd, cc=cc)
        text = subprocess.run([exe], capture_output=True, text=True, check=True).stdout
    head, words = parse_records(text, "R")
    return {"outputs": words_to_values(words, precision),
            "output_words": np.array(words, dtype=np.uint32),
            "status": head[:, 5].astype(np.int32)}


def compare_outputs(emulated: CallCounts, host: dict) -> dict:
    """Bit-for-bit comparison of the emulated and the host outputs of the same calls.

    Parameters
    ----------
    emulated : CallCounts
        From :func:`count_calls` or :func:`measure`.
    host : dict
        From :func:`host_outputs` with the same rows, function and precision.

    Returns
    -------
    dict
        ``calls``, ``identical_calls`` (every output word and the status equal),
        ``first_difference`` (call index or None) and ``max_abs_diff``.
    """
    a, b = emulated.output_words, host["output_words"]
    if a.shape != b.shape:
        return {"calls": int(len(a)), "identical_calls": 0, "first_difference": 0,
                "max_abs_diff": None}
    same = np.all(a == b, axis=1) & (emulated.status == host["status"])
    bad = np.flatnonzero(~same)
    return {"calls": int(len(same)), "identical_calls": int(same.sum()),
            "first_difference": int(bad[0]) if len(bad) else None,
            "max_abs_diff": float(np.max(np.abs(emulated.outputs - host["outputs"])))}


def qemu_compare(out_dir: str, ys, work: Optional[str] = None, timeout: float = 300) -> dict:
    """Run the Cortex-M4F float ``step`` on mps2-an386 and compare u with the host build.

    Parameters
    ----------
    out_dir : str
        Generated controller folder.
    ys : array_like, shape (n, NY)
        Measurements, one period per row.
    work : str, optional
        Build folder (default ``out_dir/build/qemu``).
    timeout : float
        Seconds for the emulator.

    Returns
    -------
    dict
        ``emulator``, ``steps``, ``ran``, ``identical_steps``, ``max_abs_du``, and
        ``instructions`` (min / median / max per step); or ``{"skipped": why}`` when
        arm-none-eabi-gcc or qemu-system-arm is missing.
    """
    missing = missing_tools(host=True)
    if missing:
        return {"skipped": f"{', '.join(missing)} not found"}
    work = work or os.path.join(os.path.abspath(out_dir), "build", "qemu")
    r = count_calls(out_dir, ys, work=os.path.join(work, "m4f"), timeout=timeout)
    cmp = compare_outputs(r, host_outputs(out_dir, ys, work=os.path.join(work, "host")))
    return {"emulator": "qemu-system-arm -M mps2-an386 (Cortex-M4F)", "steps": r.calls,
            "ran": True, "returncode": 0, "identical_steps": cmp["identical_calls"],
            "max_abs_du": cmp["max_abs_diff"], "instructions": r.stats()}


__all__ = ["CallCounts", "analyse_output", "compare_outputs", "count_calls", "host_outputs",
           "measure", "qemu_compare"]
