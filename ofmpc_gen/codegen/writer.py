"""The one writer of the project: atomic writing of a file or of a whole generated folder.

- Files are written as bytes exactly as rendered (UTF-8, '\\n' line ends); a name may
  carry one folder (``cell/file.c``: the cells of a scheduled controller).
- A folder is written whole or not at all: everything goes to a temporary
  sibling first, which then replaces the target with two renames.
- Files the generator did not write are never deleted or overwritten: an
  existing target folder may hold only files listed in its ``.ofmpc_files``
  (what the last generation wrote) and the ``build/`` folder of ``cli.py build``.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from typing import Dict, List

from ..errors import DesignError

LISTING = ".ofmpc_files"
OWNED_DIRS = ("build",)


def _owned(out_dir: str) -> set:
    path = os.path.join(out_dir, LISTING)
    if not os.path.isfile(path):
        return set()
    with open(path, encoding="utf-8") as fh:
        return {line.strip() for line in fh if line.strip()}


def foreign_entries(out_dir: str) -> List[str]:
    """Entries of ``out_dir`` this generator did not write."""
    if not os.path.isdir(out_dir):
        return []
    listed = _owned(out_dir)
    owned = listed | {n.split("/")[0] for n in listed} | {LISTING} | set(OWNED_DIRS)
    return sorted(e for e in os.listdir(out_dir) if e not in owned)


def check_out_dir(out_dir: str) -> None:
    """Refuse an output folder the generator may not write, before any work is done."""
    if not out_dir:
        raise DesignError("--out", "give the output folder: --out DIR")
    path = os.path.abspath(out_dir)
    if os.path.exists(path) and not os.path.isdir(path):
        raise DesignError("--out", f"{out_dir!r} exists and is not a folder")
    foreign = foreign_entries(path)
    if foreign:
        raise DesignError("--out", f"{out_dir!r} holds files the generator did not write "
                                   f"({', '.join(foreign[:5])}); choose an empty or new folder")
    parent = os.path.dirname(path)
    while parent and not os.path.isdir(parent):
        parent = os.path.dirname(parent)
    if not os.access(parent or ".", os.W_OK):
        raise DesignError("--out", f"cannot create {out_dir!r}: {parent!r} is not writable")


def write_tree(out_dir: str, files: Dict[str, str]) -> List[str]:
    """Write ``files`` ({name: text}) as the whole content of ``out_dir``."""
    out_dir = os.path.abspath(out_dir)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise DesignError("--out", f"{out_dir!r} exists and is not a folder")
    foreign = foreign_entries(out_dir)
    if foreign:
        raise DesignError("--out", f"{out_dir!r} holds files the generator did not write "
                                   f"({', '.join(foreign[:5])}); choose an empty or new folder")
    parent = os.path.dirname(out_dir)
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".ofmpc_tmp_", dir=parent)
    try:
        for name in sorted(files):
            parts = name.split("/")
            if (len(parts) > 2 or any(not p or p.startswith(".") or os.sep in p for p in parts)
                    or (len(parts) == 2 and parts[0] in OWNED_DIRS)):
                raise DesignError("file", f"refusing to write {name!r}")
            if len(parts) == 2:
                os.makedirs(os.path.join(tmp, parts[0]), exist_ok=True)
            with open(os.path.join(tmp, *parts), "wb") as fh:
                fh.write(files[name].encode("utf-8"))
        with open(os.path.join(tmp, LISTING), "wb") as fh:
            fh.write("".join(f"{n}\n" for n in sorted(files)).encode("utf-8"))
        if os.path.isdir(out_dir):
            for d in OWNED_DIRS:   # keep the build folder across regenerations
                if os.path.isdir(os.path.join(out_dir, d)):
                    os.rename(os.path.join(out_dir, d), os.path.join(tmp, d))
            old = out_dir + ".ofmpc_old"
            if os.path.exists(old):
                shutil.rmtree(old)
            os.rename(out_dir, old)
            os.rename(tmp, out_dir)
            shutil.rmtree(old)
        else:
            os.rename(tmp, out_dir)
    except BaseException:
        if os.path.isdir(tmp):
            shutil.rmtree(tmp)
        raise
    return [os.path.join(out_dir, n) for n in sorted(files)]


def write_file(path: str, text: str) -> str:
    """Write one file atomically (a temporary sibling, then a rename); returns the path.

    Raises
    ------
    DesignError
        Naming the path (field ``--out``) when it cannot be written.
    """
    path = os.path.abspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "wb") as fh:
            fh.write(text.encode("utf-8"))
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise DesignError("--out", f"cannot write {path!r}: {exc.strerror}") from None
    return path


def differences(out_dir: str, files: Dict[str, str]) -> List[str]:
    """Names whose bytes on disk differ from ``files`` (missing and extra included)."""
    diffs = []
    for name, text in sorted(files.items()):
        path = os.path.join(out_dir, name)
        if not os.path.isfile(path):
            diffs.append(f"{name} (missing)")
            continue
        with open(path, "rb") as fh:
            if fh.read() != text.encode("utf-8"):
                diffs.append(name)
    if os.path.isdir(out_dir):
        subdirs = {n.split("/")[0] for n in files if "/" in n}
        present = set(os.listdir(out_dir)) - subdirs
        for d in subdirs:
            if os.path.isdir(os.path.join(out_dir, d)):
                present |= {f"{d}/{e}" for e in os.listdir(os.path.join(out_dir, d))
                            if e not in OWNED_DIRS}
        extra = present - set(files) - {LISTING} - set(OWNED_DIRS)
        diffs += [f"{e} (not generated)" for e in sorted(extra)]
    return diffs
