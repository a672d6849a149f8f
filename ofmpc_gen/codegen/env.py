"""The one Jinja environment of the code generator, and where templates and static C live.

``templates/`` beside the package in a source checkout, the package data ``templates`` of
``ofmpc_gen`` when installed from a wheel.  ``*.j2`` files are Jinja templates (names and
printed numbers only: every computation happens in Python); ``*.c`` files there are
static C, copied verbatim into a generated folder (the QP algorithms).
"""
from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path

import jinja2


def templates_dir() -> Path:
    """The folder holding the templates and the static C sources."""
    checkout = Path(__file__).resolve().parents[2] / "templates"
    if checkout.is_dir():
        return checkout
    return Path(str(resources.files("ofmpc_gen"))) / "templates"


@functools.lru_cache(maxsize=1)
def environment() -> jinja2.Environment:
    """The Jinja environment every template is rendered with (strict: an undefined name fails)."""
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(templates_dir())),
                              undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                              trim_blocks=True, lstrip_blocks=True, autoescape=False)


def render(template: str, context: dict) -> str:
    """Render ``templates/<template>`` with ``context``."""
    return environment().get_template(template).render(**context)


def static_source(name: str) -> str:
    """The text of a static C file in ``templates/`` (copied verbatim into a folder)."""
    with open(templates_dir() / name, encoding="utf-8") as fh:
        return fh.read()


__all__ = ["environment", "render", "static_source", "templates_dir"]
