"""Docs that cannot rot: every shell block of the README and docs/ is read; each `flowdet` command line
must parse with the current command line (subcommand, options, choices), and every repository path a
command names must exist."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from flowdet_plugin.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL = {"bash", "sh", "shell", "console"}
REPOSITORY_DIRS = ("benchmarks", "docs", "examples", "flowdet_plugin", "renderers", "scenarios", "tests")
FENCE = re.compile(r"^```(\w*)\s*$")


def shell_lines(page: Path) -> list[tuple[int, str]]:
    """(line number, command) of every command in the page's shell blocks, continuations joined."""
    out, block, pending, start = [], None, "", 0
    for number, line in enumerate(page.read_text().splitlines(), 1):
        fence = FENCE.match(line.strip())
        if fence:
            block = fence.group(1) if block is None else None
            continue
        if block not in SHELL or not line.strip():
            continue
        start = start if pending else number
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        out.append((start, pending + line))
        pending = ""
    return out


def words(command: str) -> list[str]:
    """The command's words, without its comment."""
    return shlex.split(command, comments=True)


def repository_paths(tokens: list[str]) -> list[str]:
    """Words that name a file or folder of this repository (outputs such as runs/ are not)."""
    named = []
    for token in tokens:
        value = token.split("=", 1)[1] if token.startswith("--") and "=" in token else token
        if " " in value or any(c in value for c in "*?$<>"):
            continue
        if value.split("/", 1)[0] in REPOSITORY_DIRS and "/" in value:
            named.append(value.split(":", 1)[0])
    return named


COMMANDS = [(page, number, command) for page in PAGES for number, command in shell_lines(page)]


def test_the_readme_is_one_screen_a_section():
    assert len((ROOT / "README.md").read_text().splitlines()) < 200  # the rest lives in docs/


def test_the_pages_have_commands_to_check():
    flowdet = [c for _, _, c in COMMANDS if words(c)[:1] == ["flowdet"]]
    assert len(flowdet) >= 40, "fewer flowdet commands than the docs hold: is the block reader broken?"


@pytest.mark.parametrize(
    "page, number, command",
    [c for c in COMMANDS if words(c[2])[:1] == ["flowdet"]],
    ids=lambda v: v.name if isinstance(v, Path) else str(v)[:40],
)
def test_every_flowdet_command_line_parses(page, number, command, capsys):
    parser = build_parser()
    try:
        parser.parse_args(words(command)[1:])
    except SystemExit as exc:
        if exc.code != 0:
            pytest.fail(f"{page.name}:{number}: `{command.strip()}` does not parse: {capsys.readouterr().err.strip()}")


@pytest.mark.parametrize("page, number, command", COMMANDS, ids=lambda v: v.name if isinstance(v, Path) else None)
def test_every_repository_path_a_command_names_exists(page, number, command):
    missing = [p for p in repository_paths(words(command)) if not (ROOT / p).exists()]
    assert not missing, f"{page.name}:{number}: {missing} named but not in the repository"


def test_the_block_reader_joins_continuations_and_drops_comments(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("text\n```bash\nflowdet run a \\\n    --seed 3   # note\n```\n```python\nflowdet = 1\n```\n")
    ((number, command),) = shell_lines(page)
    assert number == 3 and words(command) == ["flowdet", "run", "a", "--seed", "3"]
    assert repository_paths(["examples/x.yaml", "runs/out", "--clip=stop_and_go:1", "benchmarks/a.py:3"]) == [
        "examples/x.yaml",
        "benchmarks/a.py",
    ]


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_and_picture_exists(page):
    targets = [t.split("#", 1)[0] for t in LINK.findall(page.read_text()) if not re.match(r"(https?:|mailto:|#)", t)]
    missing = [t for t in targets if not (page.parent / t).exists()]
    assert not missing, f"{page.name}: links to {missing}, which do not exist"


def test_every_design_reference_names_a_section_of_the_design_page():
    headings = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", (ROOT / "docs" / "design.md").read_text(), re.M))
    sources = [p for d in (*REPOSITORY_DIRS, ".") for p in (ROOT / d).glob("*" if d == "." else "**/*")]
    cited = {}
    for path in sources:
        if path.is_file() and path.suffix in {".py", ".md", ".j2", ".yaml"} and ".venv" not in path.parts:
            for section in re.findall(r"design(?:\.md)?\]?\(?[\w./]*\)? §(\d+(?:\.\d+)?)", path.read_text()):
                cited.setdefault(section, path.relative_to(ROOT))
    assert cited, "no design references found: is the pattern broken?"
    unknown = {s: str(p) for s, p in cited.items() if s not in headings}
    assert not unknown, f"sections cited but not in docs/design.md: {unknown}"
