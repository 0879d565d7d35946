"""Writing an experiment's outputs: JSON, Markdown and PNGs, each written atomically."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from matplotlib.figure import Figure

from flowdet_plugin.common.atomic import atomic_write
from flowdet_plugin.common.plotting import plt


def write_outputs(out: Path, name: str, data: dict, *, markdown: str, figures: dict[str, Figure]) -> list[Path]:
    """DIR/NAME.json, DIR/NAME.md and DIR/NAME_<fig>.png; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}.json", out / f"{name}.md"]
    atomic_write(paths[0], lambda p: p.write_text(json.dumps(data, indent=2)))
    atomic_write(paths[1], lambda p: p.write_text(markdown.rstrip() + "\n"))
    for key, fig in figures.items():
        path = out / f"{name}_{key}.png"
        atomic_write(path, lambda p: fig.savefig(p, dpi=110, bbox_inches="tight", format="png"))
        plt.close(fig)
        paths.append(path)
    return paths


def fmt(value, digits: int = 3) -> str:
    """A table cell: '–' for undefined, fixed digits for floats."""
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    """A Markdown table of ``header`` and ``rows``, each cell formatted by ``fmt``."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)
