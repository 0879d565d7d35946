"""Jinja2 for the report pages: autoescaped templates, number formatting, images embedded as data URIs."""

from __future__ import annotations

import base64
import math
from pathlib import Path

import jinja2

from flowdet_plugin.report.tables import Cell


def number(value, digits: int = 4) -> str:
    """A table value as text: '–' for none, floats to ``digits`` decimals (trailing zeros kept), the rest as is."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.{digits}f}"
    return str(value)


def image_uri(path: Path) -> str:
    """A PNG as a ``data:`` URI, so the page shows it without its folder (a CI artifact, an email)."""
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def environment() -> jinja2.Environment:
    """Templates from this package; every value is HTML-escaped and an unknown name is an error."""
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("flowdet_plugin.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.filters["number"] = number
    env.tests["cell"] = lambda value: isinstance(value, Cell)
    return env


def render_page(template: str, context: dict) -> str:
    """The HTML of ``template`` filled with ``context`` (every value escaped)."""
    return environment().get_template(template).render(**context)
