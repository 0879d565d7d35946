"""Documented figures that a test reruns: a shell block under a ``<!-- rerun by tests/test_doc_figures.py -->``
line is run as written (its ``--out`` moved into a temporary folder), and the markdown table that follows
the block must be what the command printed, line for line. Only the cheap figures carry the mark; the
rest name their command beside them for anyone to rerun."""

from __future__ import annotations

import re
import shlex
from itertools import dropwhile, takewhile
from pathlib import Path

import pytest

from flowdet_plugin.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MARK = "<!-- rerun by tests/test_doc_figures.py -->"


def marked_figures(page: Path) -> list[tuple[int, list[str], list[str]]]:
    """(line number, the command's words, the table's lines) of every marked block of ``page``."""
    lines, found = page.read_text().splitlines(), []
    for i, line in enumerate(lines):
        if line.strip() != MARK:
            continue
        start = i + 1
        assert re.match(r"^```(bash|sh)$", lines[start].strip()), (
            f"{page.name}:{start + 1}: a shell block after the mark"
        )
        end = next(j for j in range(start + 1, len(lines)) if lines[j].strip() == "```")
        command = " ".join(x.rstrip("\\").strip() for x in lines[start + 1 : end])
        after = dropwhile(lambda x: not x.strip(), lines[end + 1 :])
        table = list(takewhile(lambda x: x.startswith("|"), after))
        assert table, f"{page.name}:{i + 1}: a markdown table after the block"
        found.append((i + 1, shlex.split(command, comments=True), table))
    return found


FIGURES = [(page, n, argv, table) for page in PAGES for n, argv, table in marked_figures(page)]


def test_some_figures_are_marked():
    assert FIGURES, f"no page carries {MARK!r}"


@pytest.mark.slow
@pytest.mark.parametrize(("page", "number", "argv", "table"), FIGURES, ids=[f"{p.name}:{n}" for p, n, _, _ in FIGURES])
def test_a_marked_figure_is_what_its_command_prints(page, number, argv, table, tmp_path, capsys):
    assert argv[0] == "flowdet", f"{page.name}:{number}: a flowdet command"
    args = argv[1:]
    if "--out" in args:
        args[args.index("--out") + 1] = str(tmp_path / "out")
    main(args)
    printed = capsys.readouterr().out.splitlines()
    missing = [row for row in table if row not in printed]
    assert not missing, f"{page.name}:{number}: the command printed\n" + "\n".join(printed)
