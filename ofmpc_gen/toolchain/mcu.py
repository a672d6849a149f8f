"""MCU cross builds of a generated controller with arm-none-eabi-gcc.

``mcu_build(dir, "cortex-m4f")`` (float) or ``"cortex-m7"`` (double) compiles the
controller library (the folder manifest's ``library`` sources) for the target with
``-O2 -ffunction-sections -fdata-sections -fno-math-errno`` (sqrt becomes the FPU
instruction), and reports (:mod:`.footprint`)

- flash = .text + .rodata + .data of the library objects [bytes];
- RAM = .data + .bss of the library + sizeof(<name>_workspace) (the caller's
  static workspace) + the worst stack depth below ``<name>_step``, from the call
  graph and frame sizes of ``-fcallgraph-info=su`` (``-fstack-usage``);
- the symbols the objects import (none but memcpy/memset is expected).

:data:`TARGETS` also names the QEMU board of each target and the precisions its FPU
runs (:mod:`.qemu` measures instruction counts there).
"""
from __future__ import annotations

import glob
import os
import shutil
from typing import Dict, List, Sequence

from ..codegen.abi import symbol
from ..codegen.env import render
from ..errors import DesignError
from .build import controller_name
from .compile import BuildError
from .folders import folder_defines, folder_sources
from .footprint import imports, run_tool, section_sizes, worst_stack

#: Per target: compiler flags, the precision of ``build --target``, the precisions the
#: FPU runs in hardware, and the QEMU board with that core.
TARGETS: Dict[str, Dict[str, object]] = {
    "cortex-m4f": {"flags": ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
                             "-mfpu=fpv4-sp-d16"], "precision": "float",
                   "precisions": ("float",), "machine": "mps2-an386"},
    "cortex-m7": {"flags": ["-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard",
                            "-mfpu=fpv5-d16"], "precision": "double",
                  "precisions": ("float", "double"), "machine": "mps2-an500"},
}
MCU_OPT = ["-O2", "-ffunction-sections", "-fdata-sections", "-fno-math-errno", "-std=c99",
           "-Wall", "-Wextra"]
CROSS = "arm-none-eabi-gcc"


def check_target(target: str, precision: str) -> None:
    """Refuse an unknown target or a precision its FPU does not run.

    Parameters
    ----------
    target : str
        A key of :data:`TARGETS`.
    precision : {"float", "double"}
        Real type of the build.

    Raises
    ------
    DesignError
        Naming the field and what is allowed.
    """
    if target not in TARGETS:
        raise DesignError("target", f"must be one of {', '.join(TARGETS)}, got {target!r}")
    allowed = TARGETS[target]["precisions"]
    if precision not in allowed:
        raise DesignError("precision", f"{target} runs {' or '.join(allowed)} in hardware, "
                                       f"got {precision!r}")


def compile_objects(out_dir: str, target: str, precision: str, objdir: str,
                    extra: Sequence[str] = (), compact: bool = False) -> List[str]:
    """Cross-compile the folder's library sources, with stack-usage and call-graph files.

    Parameters
    ----------
    out_dir : str
        Generated controller folder, or a scheduled one (the scheduler and every cell:
        :mod:`.folders`).
    target : str
        A key of :data:`TARGETS`.
    precision : {"float", "double"}
        ``-D<NAME>_USE_FLOAT`` or ``-D<NAME>_USE_DOUBLE`` (scheduled: every cell's too).
    objdir : str
        Where the objects and their ``.su`` / ``.ci`` files go (created).
    extra : list of str
        More sources to compile the same way (e.g. a workspace definition).
    compact : bool
        ``-D<NAME>_QP_COMPACT`` for every controller of the folder (das: rolled loops, the
        same results).

    Returns
    -------
    list of str
        The objects, library first, then ``extra``.
    """
    check_target(target, precision)
    if shutil.which(CROSS) is None:
        raise BuildError([CROSS], "", f"{CROSS} not found (apt-get install gcc-arm-none-eabi "
                                      "libnewlib-arm-none-eabi)")
    out_dir = os.path.abspath(out_dir)
    defines = folder_defines(out_dir, precision)
    if compact:
        defines += [d.replace(f"_USE_{precision.upper()}", "_QP_COMPACT") for d in defines]
    os.makedirs(objdir, exist_ok=True)
    objs = []
    for src in folder_sources(out_dir) + list(extra):
        obj = os.path.join(objdir, os.path.basename(src)[:-2] + ".o")
        run_tool([CROSS, *TARGETS[target]["flags"], *MCU_OPT, *defines, f"-I{out_dir}",
                  "-fstack-usage", "-fcallgraph-info=su", "-c", src, "-o", obj], cwd=objdir)
        objs.append(obj)
    return objs


def mcu_build(out_dir: str, target: str) -> dict:
    """Cross-compile the controller in ``out_dir`` for ``target``; its flash/RAM report.

    Parameters
    ----------
    out_dir : str
        Generated controller folder (objects go to ``out_dir/build/<target>/``).
    target : {"cortex-m4f", "cortex-m7"}
        Cortex-M4F builds float, Cortex-M7 double.

    Returns
    -------
    dict
        ``flash_bytes``, ``ram_bytes`` (.data + .bss + workspace + worst stack),
        ``workspace_bytes``, ``stack_bytes``, ``sections``, ``imports``, ``compiler``,
        ``flags`` and ``objects``.
    """
    if target not in TARGETS:
        raise DesignError("target", f"must be one of {', '.join(TARGETS)}, got {target!r}")
    out_dir = os.path.abspath(out_dir)
    name = controller_name(out_dir)
    tg = TARGETS[target]
    prec = str(tg["precision"])
    bdir = os.path.join(out_dir, "build", target)
    os.makedirs(bdir, exist_ok=True)
    wsrc = os.path.join(bdir, "mcu_workspace.c")
    with open(wsrc, "w", encoding="utf-8") as fh:
        fh.write(render("firmware/mcu_workspace.c.j2", {"name": name}))
    objs = compile_objects(out_dir, target, prec, bdir, [wsrc])
    lib, ws = section_sizes(objs[:-1]), section_sizes(objs[-1:])
    stack, _ = worst_stack(glob.glob(os.path.join(bdir, "*.ci")), symbol(name, "step", prec))
    flash = lib["text"] + lib["rodata"] + lib["data"]
    ram = lib["data"] + lib["bss"] + ws["bss"] + stack
    return {"controller": name, "target": target, "precision": prec,
            "compiler": run_tool([CROSS, "-dumpversion"]).strip(),
            "flags": " ".join([*tg["flags"], *MCU_OPT]), "sections": lib,
            "workspace_bytes": ws["bss"], "stack_bytes": stack,
            "flash_bytes": flash, "ram_bytes": ram, "imports": imports(objs[:-1]),
            "objects": objs}


__all__ = ["CROSS", "MCU_OPT", "TARGETS", "check_target", "compile_objects", "mcu_build"]
