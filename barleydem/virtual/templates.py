"""Strict rendering of engine input templates (``templates/*``) with Jinja2.

Delimiters are ``<< name >>`` for values and ``<% ... %>`` for blocks, so they never
clash with the engines' own ``${name}``, ``$(expr)`` and ``v_name`` syntax.

Safety: every value that reaches an input file must be a finite number, a bool, or a
plain token (letters, digits, ``_ . / -``, no spaces).  Anything else, a string with a
space, ``$``, ``#``, ``&``, quotes or a newline, is refused, so no one can smuggle an
engine command (both LIGGGHTS and LAMMPS have ``shell``) through a parameter.
A variable the template uses but is not given, or one given but unused, is an error.
"""
from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path
from typing import Any, Mapping

import jinja2
import jinja2.meta

from barleydem.paths import TEMPLATE_DIR

_TOKEN = re.compile(r"^[A-Za-z0-9_./+-]+$")


class TemplateError(ValueError):
    """A template or the values given to it are invalid."""


def _finalize(value: Any) -> Any:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise TemplateError(f"non-finite number {value!r} refused in an engine input")
        return repr(value)
    if isinstance(value, str) and _TOKEN.match(value):
        return value
    raise TemplateError(f"value {value!r} refused: only numbers and plain tokens may reach an engine input")


def _environment(directory: Path) -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(directory)),
        undefined=jinja2.StrictUndefined,
        variable_start_string="<<", variable_end_string=">>",
        block_start_string="<%", block_end_string="%>",
        comment_start_string="<#", comment_end_string="#>",
        keep_trailing_newline=True, autoescape=False, finalize=_finalize,
    )


def template_hash(name: str, directory: Path = TEMPLATE_DIR) -> str:
    """SHA-256 of a template's source text (part of every run id)."""
    return hashlib.sha256((directory / name).read_bytes()).hexdigest()


def variables(name: str, directory: Path = TEMPLATE_DIR) -> set[str]:
    """The undeclared variables a template needs."""
    env = _environment(directory)
    src = (directory / name).read_text()
    return jinja2.meta.find_undeclared_variables(env.parse(src))


def render(name: str, values: Mapping[str, Any], directory: Path = TEMPLATE_DIR) -> str:
    """Render template ``name`` with ``values``.

    Raises
    ------
    TemplateError
        A needed variable is missing, a given one is unused, or a value is unsafe.
    """
    env = _environment(directory)
    needed = variables(name, directory)
    missing = sorted(needed - set(values))
    unused = sorted(set(values) - needed)
    if missing:
        raise TemplateError(f"template {name}: missing values for {', '.join(missing)}")
    if unused:
        raise TemplateError(f"template {name}: values given but not used: {', '.join(unused)}")
    try:
        return env.get_template(name).render(**values)
    except jinja2.TemplateError as exc:
        raise TemplateError(f"template {name}: {exc}") from None
