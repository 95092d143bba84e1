"""report.md from the jinja2 templates in templates/ (report.md.j2, contrast.md.j2), which share the macros of
macros.md.j2; `table` renders one markdown table with those macros for any other writer (benchmarks)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import jinja2

TEMPLATES = Path(__file__).parent / "templates"


@cache
def _env() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES),
        autoescape=False,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
    )


def render(template: str, context: dict[str, Any]) -> str:
    return _env().get_template(template).render(**context)


def table(header: Sequence[str], rows: Iterable[Sequence[Any]], rule: Sequence[str]) -> str:
    """One markdown table by the reports' own macro: `rule` the separator cells as written between the bars
    ("---" for a report, " ---: " for a right-aligned benchmark column); no newline after the last row."""
    return str(macro("grid")(list(header), [list(r) for r in rows], list(rule))).removesuffix("\n")


def macro(name: str) -> Any:
    """One of macros.md.j2's macros, to call from Python (what a writer splices into a report it does not render)."""
    return getattr(_env().get_template("macros.md.j2").module, name)
