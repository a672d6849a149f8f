"""The architecture holds: stages import only earlier stages, no import circle, small
modules and templates, docstrings on every public name, docs generated from the code."""
import ast
import os

import pytest

from conftest import ROOT

PKG = os.path.join(ROOT, "ofmpc_gen")
#: The stages in pipeline order (docs/architecture.md); a module may import its own stage
#: and earlier ones only.
STAGES = {"errors": 0, "validate": 0, "workers": 0, "fixedla": 0, "version": 0, "plants": 1,
          "api": 9.5, "design": 1, "codegen": 2, "toolchain": 3,
          "sim": 4, "certify": 5, "pipeline": 6, "schedule": 6.5, "bench": 7, "sweep": 8, "cli": 9,
          "progress": 0, "__init__": 0}


def _modules():
    out = {}
    for dp, _, fs in os.walk(PKG):
        for f in fs:
            if f.endswith(".py"):
                path = os.path.join(dp, f)
                rel = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                is_pkg = rel.endswith(".__init__")
                out[rel[:-9] if is_pkg else rel] = (path, is_pkg)
    return out


MODULES = _modules()


def _resolve(mod, is_pkg, node):
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    if node.level:
        base = base[:len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    names = [target + "." + a.name for a in node.names]
    return [n for n in names if n in MODULES] or ([target] if target in MODULES else [])


def _imports(mod):
    path, is_pkg = MODULES[mod]
    with open(path, encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            out.update(_resolve(mod, is_pkg, node))
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in MODULES)
    # importing a package's own __init__ from inside it is not an edge
    return {t for t in out if t != mod and not (MODULES[t][1] and mod.startswith(t + "."))}


GRAPH = {m: _imports(m) for m in MODULES}


def _stage(mod):
    """The stage of a module; the package's own __init__ is the public facade (lazy
    names of every stage: ``import ofmpc_gen as og``), above them all."""
    parts = mod.split(".")
    return STAGES[parts[1]] if len(parts) > 1 else max(STAGES.values())


def test_stages_import_only_earlier_stages():
    bad = [f"{m} (stage {_stage(m)}) imports {t} (stage {_stage(t)})"
           for m, ts in GRAPH.items() for t in ts if _stage(t) > _stage(m)]
    assert not bad, "\n".join(bad)


def test_no_import_circle():
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(GRAPH[m]):
            if state.get(t) == 1:
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(cycles)


def test_modules_and_templates_are_small():
    big = []
    for m, (path, _) in MODULES.items():
        with open(path, encoding="utf-8") as fh:
            n = sum(1 for _ in fh)
        if n > 400:
            big.append(f"{m}: {n} lines")
    tdir = os.path.join(ROOT, "templates")
    for f in os.listdir(tdir):
        if f.endswith(".j2"):
            with open(os.path.join(tdir, f), encoding="utf-8") as fh:
                n = sum(1 for _ in fh)
            if n > 250:
                big.append(f"templates/{f}: {n} lines")
    assert not big, "\n".join(big)


def _undocumented(tree, prefix):
    out = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) \
                and not node.name.startswith("_"):
            if ast.get_docstring(node) is None:
                out.append(f"{prefix}{node.name}")
            if isinstance(node, ast.ClassDef):
                for sub in node.body:
                    if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                            and not sub.name.startswith("_") and ast.get_docstring(sub) is None:
                        out.append(f"{prefix}{node.name}.{sub.name}")
    return out


def test_every_public_name_has_a_docstring():
    missing = []
    for m, (path, _) in MODULES.items():
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
        if ast.get_docstring(tree) is None:
            missing.append(f"{m} (module)")
        missing += _undocumented(tree, m + ".")
    assert not missing, f"{len(missing)} public names without a docstring:\n" + "\n".join(missing)


def test_readme_option_table_is_generated_from_design_options():
    from ofmpc_gen.design.settings import options_table
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        readme = fh.read()
    assert options_table() in readme, "README option table: paste ofmpc_gen.design.settings." \
                                      "options_table()"


def test_set_help_lists_every_option():
    import subprocess
    import sys
    from ofmpc_gen.design.options import option_names
    out = subprocess.run([sys.executable, os.path.join(ROOT, "cli.py"), "design", "--help"],
                         capture_output=True, text=True, timeout=60).stdout
    for name in option_names():
        assert f"  {name} " in out, name


@pytest.mark.parametrize("light", ["ofmpc_gen.cli.parser", "ofmpc_gen.design.options",
                                   "ofmpc_gen.design.settings", "ofmpc_gen.design.plants"])
def test_light_modules_do_not_load_the_numerical_stack(light):
    """--help and argument checks must not import CasADi, SciPy, Jinja or the scenarios."""
    import subprocess
    import sys
    code = (f"import sys, {light}; heavy = [m for m in ('casadi', 'scipy', 'jinja2', "
            "'control', 'matplotlib', 'ofmpc_gen.sim.scenarios.cone') if m in sys.modules]; "
            "print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
