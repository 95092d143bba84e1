"""report.md, rendered from the jinja2 template report.md.j2 beside this module."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jinja2

TEMPLATE = "report.md.j2"


def render(context: dict[str, Any]) -> str:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(Path(__file__).parent),
        autoescape=False,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
    )
    return env.get_template(TEMPLATE).render(**context)
