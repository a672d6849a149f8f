"""The generator's C lives in templates/: no Python string of ofmpc_gen holds C text.

Python computes and prints the design's numbers (the sums of :mod:`ofmpc_gen.codegen.literals`,
names, sizes); every statement, declaration, function and preprocessor line that reaches a
generated file, a harness or a benchmark build is a template (``templates/``).  This test
reads every string literal of the package (docstrings aside) for C constructs.
"""
from __future__ import annotations

import ast
import pathlib
import re

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "ofmpc_gen"

#: C constructs: a preprocessor line, an assignment to an element or member, a return
#: statement, a declaration, a control statement with its brace, a function definition
#: (prose such as "q = 0 gives no force;" is not C).
C_TEXT = re.compile(
    r"(^|\n)\s*#\s*(include\s*[<\"][\w./]+[>\"]|define\s+\w|if(n?def)?\s+\w|endif\b"
    r"|undef\s+\w)"
    r"|\b\w+(\[[^\]\n]*\]|->\w+)\s*(=|\+=|-=)\s*[^=;\n]+;"
    r"|\breturn\s+[\w(-][^;,\n]*;"
    r"|\b(static|const|extern)\s+(const\s+)?[a-z_]\w*\s+\**\w+\s*[\[(=;]"
    r"|\b(for|while|if)\s*\([^)]*\)\s*\{"
    r"|\b(void|int|real_t)\s+\w+\s*\([^)]*\)\s*\{")


def _strings(tree: ast.AST):
    """(line, text) of every string constant that is not a docstring, f-strings' literal
    parts included."""
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docs.add(id(body[0].value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and id(node) not in docs:
            yield node.lineno, node.value


def test_no_python_string_holds_c():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for line, text in _strings(ast.parse(path.read_text(encoding="utf-8"))):
            m = C_TEXT.search(text)
            if m:
                found.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {m.group(0)!r}")
    assert not found, "C text in Python strings (move it to templates/):\n" + "\n".join(found)


def test_the_scan_sees_c():
    """The pattern finds each kind of C it is meant to (a scan that cannot fail proves nothing)."""
    for text in ['#include "x.h"\n', "#define N 3\n", "y[0] = a + b;", "return j;",
                 "static const real_t S[] = {", "for (i = 0; i < N; ++i) {",
                 "int f(void) {", "#endif\n", "out[2] += rot[0] * xa[2];"]:
        assert C_TEXT.search(text), text
    for text in ["; ", "a = b; c", "the design's notes; ", "#define ", "x = y",
                 "return, memcpy included);", "z = 1 (an integrator);"]:
        assert not C_TEXT.search(text), text
