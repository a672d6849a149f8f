"""Every dotted reference to the package in its docstrings, comments, docs and README
resolves (a module, or a name in one): a reference to a module that was moved or removed
is a wrong turn for the next reader.  Relative Sphinx roles (:func:`.x.y`) in the
package's own files resolve against their package too."""
import importlib
import os
import re
import warnings

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ABSOLUTE = re.compile(r"\bofmpc_gen(?:\.[A-Za-z_][A-Za-z0-9_]*)+")
RELATIVE = re.compile(r":(?:func|class|mod|meth|attr|data|exc):`~?(\.+[A-Za-z_][\w.]*)`")


def _files():
    out = [os.path.join(ROOT, "README.md"), os.path.join(ROOT, "cli.py")]
    for top in ("ofmpc_gen", "docs"):
        for dp, _, fn in os.walk(os.path.join(ROOT, top)):
            out += [os.path.join(dp, f) for f in sorted(fn) if f.endswith((".py", ".md"))]
    return sorted(out)


def _resolves(ref: str) -> bool:
    parts = ref.split(".")
    for i in range(len(parts), 0, -1):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            if not hasattr(obj, name):
                return False
            obj = getattr(obj, name)
        return True
    return False


def _module_of(path: str) -> str:
    rel = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
    return rel[:-len(".__init__")] if rel.endswith(".__init__") else rel


def _relative(path: str, ref: str) -> str:
    mod = _module_of(path)
    pkg = mod if path.endswith("__init__.py") else mod.rsplit(".", 1)[0]
    dots = len(ref) - len(ref.lstrip("."))
    base = pkg.split(".")[:len(pkg.split(".")) - (dots - 1)]
    return ".".join(base) + "." + ref.lstrip(".")


@pytest.mark.parametrize("path", _files(), ids=lambda p: os.path.relpath(p, ROOT))
def test_every_package_reference_resolves(path):
    text = open(path, encoding="utf-8").read()
    bad = [ref for ref in sorted(set(ABSOLUTE.findall(text))) if not _resolves(ref)]
    if path.endswith(".py") and os.sep + "ofmpc_gen" + os.sep in path:
        mod = _module_of(path)
        bad += [ref for ref in sorted(set(RELATIVE.findall(text)))
                if not (_resolves(_relative(path, ref)) or _resolves(mod + "." + ref.lstrip(".")))]
    assert not bad, f"{os.path.relpath(path, ROOT)}: unresolved {bad}"


def test_the_checker_finds_a_stale_reference():
    assert _resolves("ofmpc_gen.certify.closed_loop.envelope_run")
    assert not _resolves("ofmpc_gen.generate.envelope_run")
    assert not _resolves("ofmpc_gen.certify.certificate.certify_method")
